"""The predictors' inputs of a positioned tool, named as the dataset's columns: one row builder, with which
dataset rows are written (``rows.variant_row``) and tools are scored (``scoring.predict_pairs``)."""

from __future__ import annotations

from affordance_core.model import COM_NAMES, INERTIA_NAMES, VECTOR_NAMES, ToolModel, x_offset_m
from affordance_core.scoop import ideal_scoop_grains
from affordance_core.strike import blow_and_clearance

FEATURE_NAMES = VECTOR_NAMES + INERTIA_NAMES + ("mass_kg",) + COM_NAMES + ("x_offset_m", "blow_depth_m",
                                                                     "box_clearance_m", "scoop_grains")
"""Every input a predictor may read (:func:`feature_row`)."""
FEATURES_VERSION = 4
"""How :func:`feature_row` works hammering's keyed columns out (``rows.KEYED_FEATURES``); hammering's base keys
name it too, so its rows of another formula are of another base version. 1: the ideal blow's effective mass
without the nail head's friction; 2: with it; 3: the blow struck where the tool first meets the nail head, by
whichever part (``strike.first_contact_m``), sought on 8 points of the rim; 4: over the whole head, and the box's
clearance about the nail's axis."""
SCOOP_VERSION = 1
"""How :func:`feature_row` works scooping's keyed column out (``scoop.ideal_scoop_grains``); scooping's base keys
name it. 1: the most of the inside below the grains' top at a pose of the way down whose rim dips in too, at most
what the part holds below the lowest hole a grain passes, mouth up."""


SCOOPING = "scooping_grains"
"""The task whose predictors read the ideal scoop: other tasks' rows leave it None, null in the dataset as in rows
stored before it (it takes a fraction of a second for an open part, where the rest of a row takes hundredths)."""


def feature_row(model: ToolModel, task: str | None = None) -> dict[str, float | None]:
    """The inputs of a positioned tool, keyed by ``FEATURE_NAMES``: the 10-vector, the three principal moments
    (kg*m^2), mass (kg), centre of mass (m), the pivot's X-offset (m) and the depth its ideal blow in the
    striking arm drives the nail (``strike.ideal_blow``, m: the physics a shape's family does not change) and
    how far the tool can move down at that blow before a part of it meets the box (``strike.box_clearance_m``,
    m), and the grains its ideal scoop carries out of the box (``scoop.ideal_scoop_grains``, grain volumes). Every
    task's rows carry them all, for one row builder; hammering's predictors read the blow's two, scooping's the
    scoop, which is worked out only for ``task`` scooping (or None: every task's), else None (``SCOOPING``)."""
    ideal, clearance_m = blow_and_clearance(model)
    values = (*model.vector, *model.principal_inertia_kg_m2, model.mass_kg, *model.center_of_mass_m,
              x_offset_m(model), ideal.depth_m, clearance_m)
    scoop = float(ideal_scoop_grains(model)) if task in (None, SCOOPING) else None
    return {**{name: float(value) for name, value in zip(FEATURE_NAMES[:-1], values, strict=True)},
            "scoop_grains": scoop}
