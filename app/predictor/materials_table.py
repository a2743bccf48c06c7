"""Real materials with handbook ranges and the simulator model each maps to.

Pure Python (no numpy, no torch) so the CLI can import it cheaply.

Each entry gives ranges for Young's modulus E (Pa), Poisson's ratio nu and density rho (kg/m^3),
taken from common engineering handbooks (room temperature, bulk values; woods along the grain;
granular media as bulk packings). The simulator tag is one of ``engine.materials.MATERIALS``:
metals -> metal; stiff non-metals (wood, glass, ceramic, stone, hard plastics, ice) -> rigid;
soft solids that spring back (rubber, silicone, gel, foam, leather, cork) -> elastic; soft solids
that deform permanently (clay, plasticine, dough, wax) -> plastic; granular matter -> sand;
liquids -> fluid.

Liquids have no Young's modulus. For ``fluid`` the E range is the simulator's weakly
compressible stiffness convention (engine default 2e6 Pa), not a handbook figure; nu likewise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from engine.materials import MATERIAL_ID, MATERIALS


@dataclass(frozen=True)
class Material:
    """One real material.

    name: canonical name used in prompts ("stainless steel").
    tag: simulator model, one of engine.materials.MATERIALS.
    E: (lo, hi) Young's modulus in Pa.
    nu: (lo, hi) Poisson's ratio, inside (-1, 0.5).
    rho: (lo, hi) density in kg/m^3.
    nouns: other names usable wherever the name is ("inox", "oak wood").
    adjectives: forms usable only before a noun ("wooden", "golden").
    """

    name: str
    tag: str
    E: tuple[float, float]
    nu: tuple[float, float]
    rho: tuple[float, float]
    nouns: tuple[str, ...] = field(default_factory=tuple)
    adjectives: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.tag not in MATERIALS:
            raise ValueError(f"{self.name}: tag {self.tag!r} not in {MATERIALS}")
        for lo, hi in (self.E, self.nu, self.rho):
            if not lo <= hi:
                raise ValueError(f"{self.name}: range ({lo}, {hi}) is reversed")
        if self.E[0] <= 0 or self.rho[0] <= 0:
            raise ValueError(f"{self.name}: E and rho must be > 0")
        if not (-1.0 < self.nu[0] and self.nu[1] < 0.5):
            raise ValueError(f"{self.name}: nu must lie in (-1, 0.5)")

    @property
    def tag_id(self) -> int:
        return MATERIAL_ID[self.tag]

    @property
    def all_names(self) -> tuple[str, ...]:
        return (self.name, *self.nouns)

    def log_range(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(lo, hi) of (log10 E, nu, log10 rho)."""
        return (
            (math.log10(self.E[0]), self.nu[0], math.log10(self.rho[0])),
            (math.log10(self.E[1]), self.nu[1], math.log10(self.rho[1])),
        )

    def center(self) -> tuple[float, float, float]:
        """Typical values: geometric mean of the E and rho ranges, mean of nu."""
        return (
            math.sqrt(self.E[0] * self.E[1]),
            0.5 * (self.nu[0] + self.nu[1]),
            math.sqrt(self.rho[0] * self.rho[1]),
        )


def _m(name, tag, E, nu, rho, nouns=(), adjectives=()):
    return Material(name, tag, tuple(E), tuple(nu), tuple(rho), tuple(nouns), tuple(adjectives))


G, M, K = 1e9, 1e6, 1e3

#: The table. Order is stable (indices are used in the dataset cache).
TABLE: tuple[Material, ...] = (
    # ---- metals -> metal
    _m(
        "steel",
        "metal",
        (190 * G, 215 * G),
        (0.27, 0.30),
        (7750, 8050),
        ("carbon steel", "mild steel", "tool steel", "forged steel", "hardened steel"),
        ("steely",),
    ),
    _m(
        "stainless steel",
        "metal",
        (190 * G, 203 * G),
        (0.27, 0.31),
        (7700, 8000),
        ("inox", "surgical steel", "chrome steel", "brushed steel"),
        (),
    ),
    _m(
        "cast iron",
        "metal",
        (100 * G, 170 * G),
        (0.21, 0.29),
        (6800, 7400),
        ("iron", "wrought iron", "pig iron"),
        ("iron",),
    ),
    _m(
        "aluminium",
        "metal",
        (68 * G, 72 * G),
        (0.32, 0.34),
        (2640, 2810),
        ("aluminum", "aluminium alloy", "aluminum alloy", "anodized aluminum"),
        (),
    ),
    _m("copper", "metal", (110 * G, 130 * G), (0.33, 0.35), (8900, 8960), ("red copper",), ("coppery",)),
    _m("brass", "metal", (97 * G, 110 * G), (0.33, 0.35), (8400, 8730), ("yellow brass",), ("brazen",)),
    _m("bronze", "metal", (96 * G, 120 * G), (0.33, 0.35), (7400, 8900), ("cast bronze",), ()),
    _m("titanium", "metal", (105 * G, 120 * G), (0.32, 0.34), (4430, 4510), ("titanium alloy",), ()),
    _m(
        "gold",
        "metal",
        (77 * G, 80 * G),
        (0.42, 0.44),
        (19200, 19320),
        ("solid gold", "pure gold"),
        ("golden", "gilded"),
    ),
    _m("silver", "metal", (72 * G, 83 * G), (0.36, 0.38), (10400, 10500), ("sterling silver",), ("silvery",)),
    _m("lead", "metal", (14 * G, 18 * G), (0.42, 0.44), (11300, 11350), ("lead metal",), ("leaden",)),
    _m("tin", "metal", (47 * G, 50 * G), (0.33, 0.36), (7260, 7310), ("pewter", "tin metal"), ()),
    _m("nickel", "metal", (190 * G, 210 * G), (0.30, 0.32), (8850, 8910), ("nickel alloy",), ()),
    # ---- stiff non-metals -> rigid
    _m(
        "oak",
        "rigid",
        (9 * G, 13 * G),
        (0.30, 0.40),
        (600, 900),
        ("oak wood", "oakwood", "white oak"),
        ("oaken",),
    ),
    _m(
        "pine",
        "rigid",
        (8 * G, 11 * G),
        (0.30, 0.40),
        (350, 550),
        ("pine wood", "pinewood", "spruce", "fir"),
        (),
    ),
    _m(
        "wood",
        "rigid",
        (8 * G, 14 * G),
        (0.30, 0.40),
        (450, 800),
        ("timber", "hardwood", "walnut", "maple", "birch", "beech", "ash wood", "cherry wood", "plywood"),
        ("wooden",),
    ),
    _m("bamboo", "rigid", (15 * G, 20 * G), (0.30, 0.35), (600, 800), ("bamboo cane",), ()),
    _m(
        "glass",
        "rigid",
        (60 * G, 75 * G),
        (0.21, 0.24),
        (2400, 2600),
        ("soda-lime glass", "tempered glass", "crystal", "borosilicate glass"),
        ("glassy",),
    ),
    _m(
        "ceramic",
        "rigid",
        (60 * G, 100 * G),
        (0.20, 0.26),
        (2200, 2500),
        ("porcelain", "stoneware", "earthenware", "china", "terracotta", "fired clay"),
        (),
    ),
    _m(
        "granite",
        "rigid",
        (40 * G, 70 * G),
        (0.20, 0.30),
        (2600, 2800),
        ("stone", "rock", "basalt"),
        ("stony",),
    ),
    _m("marble", "rigid", (50 * G, 70 * G), (0.25, 0.30), (2550, 2750), ("limestone",), ()),
    _m("concrete", "rigid", (25 * G, 40 * G), (0.15, 0.22), (2300, 2400), ("cement", "brick"), ()),
    _m(
        "ice",
        "rigid",
        (8.5 * G, 10 * G),
        (0.31, 0.36),
        (900, 920),
        ("frozen water", "ice cube"),
        ("icy", "frozen"),
    ),
    _m(
        "abs plastic",
        "rigid",
        (2.0 * G, 2.6 * G),
        (0.33, 0.37),
        (1030, 1080),
        ("abs", "hard plastic", "plastic", "rigid plastic", "molded plastic"),
        ("plastic",),
    ),
    _m("polycarbonate", "rigid", (2.2 * G, 2.5 * G), (0.36, 0.38), (1190, 1220), ("lexan",), ()),
    _m(
        "acrylic",
        "rigid",
        (2.7 * G, 3.3 * G),
        (0.35, 0.40),
        (1170, 1190),
        ("plexiglass", "perspex", "pmma"),
        (),
    ),
    _m("nylon", "rigid", (2.0 * G, 4.0 * G), (0.39, 0.41), (1130, 1150), ("polyamide",), ()),
    _m("pvc", "rigid", (2.4 * G, 4.1 * G), (0.38, 0.40), (1300, 1450), ("rigid pvc", "vinyl"), ()),
    _m("polypropylene", "rigid", (1.3 * G, 1.8 * G), (0.40, 0.45), (900, 910), ("pp plastic",), ()),
    _m("bone", "rigid", (15 * G, 25 * G), (0.28, 0.32), (1800, 2000), ("ivory", "antler"), ("bony",)),
    _m(
        "carbon fiber",
        "rigid",
        (70 * G, 150 * G),
        (0.25, 0.30),
        (1550, 1600),
        ("carbon fibre", "fiberglass", "composite"),
        (),
    ),
    # ---- soft solids that spring back -> elastic
    _m(
        "rubber",
        "elastic",
        (10 * M, 100 * M),
        (0.47, 0.49),
        (1000, 1200),
        ("natural rubber", "vulcanized rubber", "hard rubber"),
        ("rubbery",),
    ),
    _m(
        "silicone",
        "elastic",
        (1 * M, 50 * M),
        (0.47, 0.49),
        (1100, 1300),
        ("silicone rubber", "soft silicone"),
        (),
    ),
    _m(
        "latex", "elastic", (1 * M, 10 * M), (0.47, 0.49), (920, 1000), ("latex rubber", "balloon rubber"), ()
    ),
    _m(
        "gelatin",
        "elastic",
        (3 * K, 30 * K),
        (0.42, 0.48),
        (1000, 1100),
        ("jelly", "jello", "gel", "hydrogel", "agar", "gelatine", "pudding"),
        ("jelly-like", "gelatinous", "wobbly"),
    ),
    _m(
        "gummy candy",
        "elastic",
        (100 * K, 1 * M),
        (0.45, 0.49),
        (1200, 1300),
        ("gummy", "gummy bear"),
        ("chewy",),
    ),
    _m(
        "foam",
        "elastic",
        (50 * K, 500 * K),
        (0.20, 0.35),
        (20, 100),
        ("sponge", "polyurethane foam", "memory foam", "foam rubber", "styrofoam"),
        ("spongy", "foamy"),
    ),
    _m(
        "leather",
        "elastic",
        (20 * M, 200 * M),
        (0.35, 0.45),
        (860, 1000),
        ("cowhide", "suede"),
        ("leathern",),
    ),
    _m("cork", "elastic", (13 * M, 50 * M), (0.00, 0.10), (120, 300), ("cork bark", "wine cork"), ("corky",)),
    _m("marshmallow", "elastic", (5 * K, 50 * K), (0.30, 0.45), (200, 500), ("marshmallows",), ()),
    _m(
        "plant tissue",
        "elastic",
        (5 * M, 50 * M),
        (0.30, 0.45),
        (700, 1000),
        ("leaf", "petal", "fresh stem", "green stalk", "flower petals"),
        ("leafy", "fleshy"),
    ),
    _m(
        "plush fabric",
        "elastic",
        (10 * K, 100 * K),
        (0.20, 0.30),
        (50, 200),
        ("fabric", "cloth", "felt", "stuffed cotton", "plush", "wool"),
        ("fluffy", "cushy"),
    ),
    # ---- soft solids that deform permanently -> plastic
    _m(
        "clay",
        "plastic",
        (100 * K, 10 * M),
        (0.35, 0.45),
        (1600, 2000),
        ("wet clay", "modeling clay", "mud"),
        ("clayey",),
    ),
    _m(
        "plasticine",
        "plastic",
        (100 * K, 1 * M),
        (0.40, 0.45),
        (1400, 1800),
        ("play-doh", "playdough", "modelling compound", "putty"),
        (),
    ),
    _m(
        "dough",
        "plastic",
        (1 * K, 50 * K),
        (0.40, 0.48),
        (1100, 1300),
        ("bread dough", "pizza dough", "pastry"),
        ("doughy",),
    ),
    _m(
        "wax",
        "plastic",
        (100 * M, 500 * M),
        (0.40, 0.45),
        (880, 930),
        ("paraffin", "candle wax", "beeswax"),
        ("waxy",),
    ),
    _m(
        "butter",
        "plastic",
        (100 * K, 2 * M),
        (0.40, 0.48),
        (900, 940),
        ("margarine", "cold butter"),
        ("buttery",),
    ),
    # ---- granular -> sand
    _m("sand", "sand", (10 * M, 100 * M), (0.25, 0.35), (1500, 1700), ("dry sand", "beach sand"), ("sandy",)),
    _m("wet sand", "sand", (30 * M, 100 * M), (0.30, 0.40), (1900, 2100), ("damp sand", "moist sand"), ()),
    _m(
        "soil", "sand", (5 * M, 50 * M), (0.30, 0.40), (1200, 1600), ("dirt", "earth", "topsoil"), ("earthy",)
    ),
    _m("gravel", "sand", (100 * M, 200 * M), (0.20, 0.35), (1500, 1800), ("pebbles", "crushed rock"), ()),
    _m("snow", "sand", (1 * M, 10 * M), (0.20, 0.30), (100, 500), ("powder snow", "packed snow"), ("snowy",)),
    _m(
        "rice",
        "sand",
        (1 * M, 10 * M),
        (0.25, 0.35),
        (750, 900),
        ("grain", "grains", "wheat", "beans", "seeds", "lentils"),
        (),
    ),
    _m("sugar", "sand", (5 * M, 20 * M), (0.25, 0.35), (800, 900), ("salt", "granulated sugar"), ()),
    # ---- liquids -> fluid (E, nu: simulator convention)
    _m(
        "water", "fluid", (1 * M, 5 * M), (0.30, 0.40), (997, 1000), ("fresh water", "tap water"), ("watery",)
    ),
    _m("honey", "fluid", (1 * M, 5 * M), (0.30, 0.40), (1380, 1450), ("liquid honey",), ()),
    _m(
        "olive oil",
        "fluid",
        (1 * M, 5 * M),
        (0.30, 0.40),
        (900, 920),
        ("oil", "cooking oil", "vegetable oil"),
        ("oily",),
    ),
    _m("milk", "fluid", (1 * M, 5 * M), (0.30, 0.40), (1027, 1035), ("whole milk",), ("milky",)),
    _m(
        "syrup",
        "fluid",
        (1 * M, 5 * M),
        (0.30, 0.40),
        (1320, 1370),
        ("maple syrup", "corn syrup"),
        ("syrupy",),
    ),
    _m("mercury", "fluid", (1 * M, 5 * M), (0.30, 0.40), (13500, 13550), ("quicksilver", "liquid metal"), ()),
    _m("lava", "fluid", (1 * M, 5 * M), (0.30, 0.40), (2500, 3100), ("molten rock", "magma"), ("molten",)),
    _m(
        "seawater",
        "fluid",
        (1 * M, 5 * M),
        (0.30, 0.40),
        (1020, 1030),
        ("salt water", "sea water", "brine"),
        (),
    ),
)

BY_NAME: dict[str, Material] = {m.name: m for m in TABLE}
MATERIAL_INDEX: dict[str, int] = {m.name: i for i, m in enumerate(TABLE)}


def lookup_names() -> list[tuple[str, int]]:
    """(phrase, table index) for every name and noun synonym (the text-lookup baseline's keys)."""
    out = []
    for i, m in enumerate(TABLE):
        for n in m.all_names:
            out.append((n, i))
    return out


def by_tag(tag: str) -> list[Material]:
    return [m for m in TABLE if m.tag == tag]
