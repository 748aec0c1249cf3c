# Ground-truth segmenter with a distance-dependent miss / look-alike confusion model (docs/prpsearcher.md).
name: gt
seed: ${seed}
classes: [road, sidewalk, parking lot, lawn, building, shop, signboard, billboard, poster, sign, pole, car, police car, truck, jeep, bus station, garbage station, vending machine, fire hydrant, bench, pavilion, railing, cabinet, tree]
min_pixels: 12
near_distance: 15.0
far_distance: 100.0
miss_near: 0.02
miss_far: 0.5
confusion_near: 0.0
confusion_far: 0.4
