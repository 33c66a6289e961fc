"""Object categories the house generator places, and how ProcTHOR's object types map
onto them. Names are lower case with spaces, as the knowledge file and prompts use."""

# The six HM3D ObjectNav target categories.
HM3D_TARGETS: tuple[str, ...] = ("chair", "bed", "potted plant", "toilet", "tv", "couch")

# ProcTHOR object type -> our category. ArmChair folds into "chair" as HM3D does.
PROCTHOR_TO_CATEGORY: dict[str, str] = {
    "Chair": "chair",
    "ArmChair": "chair",
    "Sofa": "couch",
    "Bed": "bed",
    "Toilet": "toilet",
    "Television": "tv",
    "HousePlant": "potted plant",
    "DiningTable": "dining table",
    "CoffeeTable": "coffee table",
    "SideTable": "side table",
    "Desk": "desk",
    "Dresser": "dresser",
    "TVStand": "tv stand",
    "FloorLamp": "floor lamp",
    "ShelvingUnit": "shelving unit",
    "Fridge": "refrigerator",
    "CounterTop": "kitchen counter",
    "Sink": "sink",
    "Stool": "stool",
    "GarbageCan": "trash can",
    "Ottoman": "ottoman",
    "Painting": "picture",
    "Vase": "vase",
    "WashingMachine": "washing machine",
    "ClothesDryer": "clothes dryer",
    "LaundryHamper": "laundry hamper",
    "DogBed": "dog bed",
    "Laptop": "laptop",
    "Microwave": "microwave",
    "Safe": "safe",
}

CATEGORIES: tuple[str, ...] = tuple(sorted(set(PROCTHOR_TO_CATEGORY.values())))

# The small objects ProcTHOR's receptacles.json puts on surfaces that are not categories
# above: ProcTHOR type -> our category, named as the agent's knowledge file names the
# same thing where it has one (clock, table lamp, coffee maker, computer, towel). Kept
# apart from PROCTHOR_TO_CATEGORY, whose keys decide which floor types and group members
# the furnisher draws: adding them there would move every house's furniture. They are
# never ObjectNav targets, only what a detector sees (docs/houses.md, "Small objects").
SMALL_OBJECT_TO_CATEGORY: dict[str, str] = {
    "AlarmClock": "clock", "Apple": "apple", "BaseballBat": "baseball bat",
    "BasketBall": "basketball", "Book": "book", "Bottle": "bottle", "Bowl": "bowl", "Box": "box",
    "Bread": "bread", "ButterKnife": "butter knife", "CD": "cd", "Candle": "candle",
    "CellPhone": "cell phone", "Cloth": "cloth", "CoffeeMachine": "coffee maker",
    "CreditCard": "credit card", "Cup": "cup", "DeskLamp": "table lamp", "Desktop": "computer",
    "DishSponge": "sponge", "Dumbbell": "dumbbell", "Egg": "egg", "Fork": "fork",
    "HandTowel": "towel", "Kettle": "kettle", "KeyChain": "keychain", "Knife": "knife",
    "Ladle": "ladle", "Lettuce": "lettuce", "Mug": "mug", "Newspaper": "newspaper", "Pan": "pan",
    "PaperTowelRoll": "paper towel roll", "Pen": "pen", "Pencil": "pencil",
    "PepperShaker": "pepper shaker", "Pillow": "pillow", "Plate": "plate", "Pot": "pot",
    "Potato": "potato", "RemoteControl": "remote control", "SaltShaker": "salt shaker",
    "SoapBar": "soap bar", "SoapBottle": "soap bottle", "Spatula": "spatula", "Spoon": "spoon",
    "SprayBottle": "spray bottle", "Statue": "statue", "TableTopDecor": "table decor",
    "TeddyBear": "teddy bear", "TennisRacket": "tennis racket", "TissueBox": "tissue box",
    "Toaster": "toaster", "ToiletPaper": "toilet paper", "Tomato": "tomato", "Watch": "watch",
    "WineBottle": "wine bottle",
}

SMALL_OBJECT_CATEGORIES: tuple[str, ...] = tuple(sorted(set(SMALL_OBJECT_TO_CATEGORY.values())))

# Every category a house object may have (house files are checked against it).
HOUSE_CATEGORIES: tuple[str, ...] = tuple(sorted(set(CATEGORIES) | set(SMALL_OBJECT_CATEGORIES)))
