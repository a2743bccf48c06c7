"""Held-out prompts written the way users describe real things, with handbook values as truth.

None of these sentences comes from the dataset's templates; most objects are not dataset categories.
Each row: (global prompt, part prompt or None, handbook material name, vague word or None). The
truth is the material's typical value (the middle of its log range); a vague word moves the truth
of the quantity it names to the matching end of the range (1/8 or 7/8 of the log range), which is
what the word means for a material of known kind. Scored by ``score_user_prompts``: the simulator
model, |log10 E| and |log10 rho| errors, the nu error, and whether the predicted E and rho lie
inside the material's handbook range.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: (global prompt, part prompt or None, handbook material, vague word: soft/stiff/heavy/light or None)
USER_PROMPTS: tuple[tuple[str, str | None, str, str | None], ...] = (
    ("a kitchen knife", "a stainless steel kitchen knife", "stainless steel", None),
    ("a chef's knife", "the blade is forged carbon steel", "steel", None),
    ("a chef's knife", "a walnut handle", "wood", None),
    ("a claw hammer", "a cast iron head", "cast iron", None),
    ("a wine glass", "thin crystal glass", "glass", None),
    ("a coffee mug", "a porcelain mug", "ceramic", None),
    ("a water bottle", "a clear plexiglass bottle", "acrylic", None),
    ("a water bottle", "the water inside", "water", None),
    ("a jar of honey", "honey", "honey", None),
    ("a bath toy", "a soft rubber duck", "rubber", "soft"),
    ("a bath toy", "a stiff rubber duck", "rubber", "stiff"),
    ("a car", "a black rubber tire", "rubber", None),
    ("a sandcastle", "wet sand", "wet sand", None),
    ("a sandbox", "dry beach sand", "sand", None),
    ("a dessert", "a wobbly gelatin jelly", "gelatin", None),
    ("a tool", "an oak handle", "oak", None),
    ("a wine bottle", "cork", "cork", None),
    ("a golden flower", None, "gold", None),
    ("a wedding ring", "a pure gold ring", "gold", None),
    ("a spoon", "a sterling silver spoon", "silver", None),
    ("a frying pan", "an aluminum pan", "aluminium", None),
    ("a plumbing pipe", "a copper pipe", "copper", None),
    ("a church bell", "a bronze bell", "bronze", None),
    ("a trumpet", "a shiny brass trumpet", "brass", None),
    ("a fishing sinker", "a lump of lead", "lead", None),
    ("a phone case", "a squishy silicone phone case", "silicone", "soft"),
    ("a party balloon", "a latex balloon", "latex", None),
    ("a belt", "a leather strap", "leather", None),
    ("a yoga block", "a light cork block", "cork", "light"),
    ("a chew toy", "hard nylon", "nylon", "stiff"),
    ("a toy brick", "a lego brick made of abs plastic", "abs plastic", None),
    ("a bowl of rice", "uncooked rice grains", "rice", None),
    ("a glass of milk", "milk", "milk", None),
    ("a stack of pancakes", "maple syrup", "syrup", None),
    ("a volcano", "glowing molten lava", "lava", None),
    ("a thermometer", "liquid mercury", "mercury", None),
    ("a garden fence", "a pine plank", "pine", None),
    ("a fishing rod", "a bamboo rod", "bamboo", None),
    ("a sculpture", "soft modeling clay", "clay", "soft"),
    ("a kid's toy", "a ball of play-doh", "plasticine", None),
    ("a bridge pier", "reinforced concrete", "concrete", None),
    ("a helmet", "a polycarbonate visor", "polycarbonate", None),
    ("a racing bike", "a carbon fibre frame", "carbon fiber", None),
    ("a campfire treat", "a toasted marshmallow", "marshmallow", None),
    ("a tree branch", "a fresh green leaf", "plant tissue", None),
    ("a snowman", "packed snow", "snow", None),
    ("a flower pot", "potting soil", "soil", None),
    ("a garden path", "loose gravel", "gravel", None),
    ("a statue", "white marble", "marble", None),
    ("an ice sculpture", "carved ice", "ice", None),
    ("a candle", "paraffin wax", "wax", None),
    ("a pizza", "raw pizza dough", "dough", None),
    ("a teddy bear", "a plush teddy bear", "plush fabric", None),
    ("a kitchen sponge", "a yellow foam sponge", "foam", None),
    ("a gummy bear", "a chewy gummy bear", "gummy candy", None),
    ("a heavy anvil", "a heavy steel anvil", "steel", "heavy"),
    ("a knife block", "a heavy oak block", "oak", "heavy"),
    ("a skateboard", "a stiff maple deck", "wood", "stiff"),
)


def truth_of(material: str, vague: str | None) -> dict[str, Any]:
    """Handbook truth of a row: tag, raw (log10 E, nu, log10 rho), and the log ranges."""
    from app.predictor.dataset import MODIFIERS, QTY_INDEX
    from app.predictor.materials_table import TABLE

    m = next(x for x in TABLE if x.name == material)
    lo, hi = (np.array(r) for r in m.log_range())
    t = 0.5 * (lo + hi)
    if vague is not None:  # the dataset's convention: the vague word's end of the range
        name, side, _ = MODIFIERS[vague]
        q = QTY_INDEX[name]
        t[q] = lo[q] + (0.125 if side < 0 else 0.875) * (hi[q] - lo[q])
    return {"tag": m.tag, "val": t, "lo": lo, "hi": hi}


def score_user_prompts(
    checkpoint=None, modes=("blend", "model"), n_points: int = 2000, **kw
) -> dict[str, Any]:
    """Run every row through ``predict_object`` on a unit box; per-row results and per-mode summary."""
    from app.predictor.api import predict_object
    from engine.materials import MATERIALS

    pts = np.random.default_rng(0).random((n_points, 3)).astype(np.float32)
    rows, summ = [], {}
    for g, part, mat, vague in USER_PROMPTS:
        tr = truth_of(mat, vague)
        row: dict[str, Any] = {
            "global": g,
            "part": part,
            "truth": mat,
            "vague": vague,
            "truth_tag": tr["tag"],
            "truth_E": float(10 ** tr["val"][0]),
            "truth_nu": float(tr["val"][1]),
            "truth_rho": float(10 ** tr["val"][2]),
        }
        for mode in modes:
            pi = None if part is None else np.zeros(n_points, np.int32)
            prompts = [] if part is None else [part]
            r = predict_object(pts, pi, prompts, g, checkpoint=checkpoint, mode=mode, **kw)  # type: ignore[arg-type]
            tag = MATERIALS[int(np.bincount(r["material"].astype(np.int64), minlength=6).argmax())]
            le, nu, lr = (
                math.log10(float(np.median(r["E"]))),
                float(np.median(r["nu"])),
                math.log10(float(np.median(r["rho"]))),
            )
            row[mode] = {
                "tag": tag,
                "E": 10**le,
                "nu": nu,
                "rho": 10**lr,
                "tag_ok": tag == tr["tag"],
                "logE_err": abs(le - tr["val"][0]),
                "nu_err": abs(nu - tr["val"][1]),
                "logrho_err": abs(lr - tr["val"][2]),
                "in_range": bool(
                    tr["lo"][0] - 1e-6 <= le <= tr["hi"][0] + 1e-6
                    and tr["lo"][2] - 1e-6 <= lr <= tr["hi"][2] + 1e-6
                ),
            }
        rows.append(row)
    for mode in modes:
        rs = [r[mode] for r in rows]
        summ[mode] = {
            "acc": float(np.mean([r["tag_ok"] for r in rs])),
            "logE": float(np.mean([r["logE_err"] for r in rs])),
            "nu": float(np.mean([r["nu_err"] for r in rs])),
            "logrho": float(np.mean([r["logrho_err"] for r in rs])),
            "in_range": float(np.mean([r["in_range"] for r in rs])),
            "n": len(rs),
        }
    return {"rows": rows, "summary": summ}
