"""The offline reasoner's commonsense table: what a city object is, what it looks like, what is near it.

Weights are in [0, 1]: how strongly seeing the row's neighbour suggests the target is close.
They encode ordinary urban layout (cars stand in parking lots and on roads, shop signs hang
on shop fronts, garbage stations stand on sidewalks or in pavilions, ...), not any scene.
"""
from __future__ import annotations

CLASSES = (
    "road", "sidewalk", "parking lot", "lawn", "building", "shop", "signboard", "billboard", "poster", "sign",
    "pole", "car", "police car", "truck", "jeep", "bus station", "garbage station", "vending machine",
    "fire hydrant", "bench", "pavilion", "railing", "cabinet", "tree",
)

# dataset category -> the classes a target of that category belongs to
CATEGORY_CLASSES = {
    "vehicle": ("car", "police car", "truck", "jeep"),
    "building": ("building",),
    "shop": ("shop", "signboard"),
    "billboard": ("billboard", "poster"),
    "sign": ("sign", "signboard"),
    "facility": ("bus station", "garbage station", "vending machine", "fire hydrant", "bench", "pavilion",
                 "railing", "cabinet"),
}

# words in a target text -> the class they name (longest phrase wins)
WORDS = {
    "car": "car", "cars": "car", "sedan": "car", "taxi": "car", "police car": "police car", "police": "police car",
    "truck": "truck", "pickup": "truck", "pickup truck": "truck", "van": "truck", "jeep": "jeep", "suv": "jeep",
    "vehicle": "car", "building": "building", "buildings": "building", "house": "building", "tower": "building",
    "wall": "building", "window": "building", "floor": "building", "residential": "building", "office": "building",
    "shop": "shop", "store": "shop", "cafe": "shop", "coffee": "shop", "restaurant": "shop", "bank": "shop",
    "supermarket": "shop", "mart": "shop", "familymart": "shop", "books": "signboard", "signboard": "signboard",
    "shop sign": "signboard", "billboard": "billboard", "advertisement": "billboard", "poster": "poster",
    "sign": "sign", "signs": "sign", "road sign": "sign", "traffic sign": "sign", "pole": "pole",
    "lamp": "pole", "street light": "pole", "bus station": "bus station", "bus stop": "bus station",
    "garbage": "garbage station", "trash": "garbage station", "garbage station": "garbage station",
    "bin": "garbage station", "trash cans": "garbage station", "recycling": "garbage station",
    "vending machine": "vending machine", "vending": "vending machine", "hydrant": "fire hydrant",
    "fire hydrant": "fire hydrant", "bench": "bench", "pavilion": "pavilion", "kiosk": "pavilion",
    "roof": "pavilion", "railing": "railing", "fence": "railing", "gate": "railing", "cabinet": "cabinet",
    "box": "cabinet", "tree": "tree", "trees": "tree", "lawn": "lawn", "grass": "lawn", "park": "lawn",
    "parking": "parking lot", "parking lot": "parking lot", "parking space": "parking lot", "road": "road",
    "street": "road", "sidewalk": "sidewalk", "pavement": "sidewalk",
}

# class -> {neighbour class: weight}
NEAR = {
    "car": {"parking lot": 0.8, "road": 0.6, "car": 0.5, "truck": 0.4, "jeep": 0.4, "sidewalk": 0.3, "building": 0.3},
    "police car": {"road": 0.6, "parking lot": 0.6, "car": 0.5, "building": 0.3},
    "truck": {"parking lot": 0.7, "road": 0.7, "car": 0.5, "building": 0.3},
    "jeep": {"parking lot": 0.8, "road": 0.6, "car": 0.5, "sidewalk": 0.3},
    "building": {"sidewalk": 0.5, "shop": 0.5, "signboard": 0.5, "road": 0.4, "tree": 0.3, "lawn": 0.3},
    "shop": {"signboard": 0.8, "building": 0.7, "sidewalk": 0.5, "poster": 0.4, "vending machine": 0.3},
    "signboard": {"shop": 0.8, "building": 0.7, "sidewalk": 0.4, "sign": 0.4},
    "billboard": {"pole": 0.5, "road": 0.5, "sidewalk": 0.5, "building": 0.4},
    "poster": {"building": 0.7, "shop": 0.6, "signboard": 0.5, "billboard": 0.4},
    "sign": {"building": 0.6, "signboard": 0.6, "shop": 0.5, "pole": 0.5, "road": 0.3},
    "pole": {"road": 0.6, "sidewalk": 0.6, "sign": 0.4},
    "bus station": {"road": 0.7, "sidewalk": 0.7, "sign": 0.4, "pole": 0.3},
    "garbage station": {"sidewalk": 0.5, "pavilion": 0.5, "cabinet": 0.5, "building": 0.4, "parking lot": 0.4},
    "vending machine": {"sidewalk": 0.6, "building": 0.5, "shop": 0.5, "bus station": 0.3},
    "fire hydrant": {"sidewalk": 0.7, "road": 0.5, "building": 0.3},
    "bench": {"sidewalk": 0.6, "lawn": 0.6, "tree": 0.6, "bus station": 0.4},
    "pavilion": {"lawn": 0.7, "tree": 0.6, "garbage station": 0.4, "bench": 0.4},
    "railing": {"road": 0.6, "sidewalk": 0.6, "lawn": 0.4, "building": 0.3},
    "cabinet": {"sidewalk": 0.5, "building": 0.5, "lawn": 0.4, "parking lot": 0.4},
    "tree": {"lawn": 0.8, "sidewalk": 0.5, "road": 0.3},
    "road": {"sidewalk": 0.6, "car": 0.5},
    "sidewalk": {"road": 0.6, "building": 0.5},
    "parking lot": {"car": 0.8, "road": 0.5},
    "lawn": {"tree": 0.8, "sidewalk": 0.4},
}

# classes that look alike from afar (the target's look-alikes are attractive too: they may be it)
# objects that are a face on a wall or a stand: their centre is where the view's range ends, not
# half their width behind it, as for a building or a vehicle
FLAT = ("shop", "signboard", "sign", "billboard", "poster")

# faces whose lettering is a small part of them (a poster's title, an advert's slogan): unreadable
# at confirmation range even when the face fills a good part of the view
SMALL_PRINT = ("poster", "billboard")

# a part a segmenter labels apart from the target, that shows the target's name: a shop's signboard
PARTS = {"shop": ("signboard",)}

# where that part sits: the share of the object's height above its top that its name is read
# over (a shop's signboard is mounted on the wall just above the front a segmenter calls "shop")
PART_ABOVE = {"shop": 0.5}

# targets whose face is their lettering: one wholly in view on which the name was not read is never confirmed
# (seen obliquely, an other shop's signboard of the same colour reads as nothing, like the target)
LETTER_FACES = ("sign", "signboard")

# objects a near view shows only part of (a facade, not the building the target image shows): one
# sighted whole from afar at `recall_score` and reached is confirmed at `recall_threshold`
RECALLED = ("building",)

LOOK_ALIKE = (
    ("car", "police car", "jeep", "truck"),
    ("sign", "signboard", "billboard", "poster"),
    ("garbage station", "cabinet", "vending machine"),
    ("bus station", "pavilion"),
    ("shop", "building"),
)

# colour words a target text may use -> the colour names (below) a pixel of that colour gets;
# "silver" reads as grey or white under daylight, "beige" as beige or white
COLOUR_WORDS = {
    "white": ("white",), "black": ("black",), "grey": ("grey",), "gray": ("grey",), "silver": ("grey", "white"),
    "red": ("red",), "orange": ("orange",), "yellow": ("yellow",), "green": ("green",), "dark green": ("green",),
    "blue": ("blue",), "light blue": ("blue",), "purple": ("purple",), "pink": ("pink", "red"),
    "brown": ("brown", "orange"), "beige": ("beige", "white"),
}
COLOUR_NAMES = ("white", "black", "grey", "red", "orange", "yellow", "green", "blue", "purple", "pink", "brown", "beige")
# hue bands (OpenCV hue, 0..180) of the chromatic names; brown and beige are dark / pale oranges
HUE_BANDS = (((0, 8), "red"), ((8, 20), "orange"), ((20, 35), "yellow"), ((35, 85), "green"), ((85, 132), "blue"),
             ((132, 150), "purple"), ((150, 170), "pink"), ((170, 181), "red"))
# words that end the phrase describing the target itself ("a red hydrant | next to a yellow jeep")
RELATION_WORDS = ("next to", "beside", "parked", "standing", "posted", "on poles", "on a", "on the", "in front of",
                  "near", "behind", "across")
