# Grounded-SAM from RGB alone: Grounding DINO boxes for the text prompts, a SAM mask per box
# (docs/segmenters.md). The paper's models and thresholds; the weights must be in the Hugging Face
# cache (`hf download IDEA-Research/grounding-dino-tiny`, `hf download facebook/sam-vit-huge`) or local directories.
name: grounded_sam
detector: IDEA-Research/grounding-dino-tiny
sam: facebook/sam-vit-huge
box_threshold: 0.4
text_threshold: 0.25
nms_iou: 0.5
nms_scope: label
max_boxes: 20
classes: [road, sidewalk, parking lot, lawn, building, shop, signboard, billboard, poster, sign, pole, car, police car, truck, jeep, bus station, garbage station, vending machine, fire hydrant, bench, pavilion, railing, cabinet, tree]
device: auto
dtype: auto
sam_batch_size: 16
