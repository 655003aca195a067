"""Drape a box mesh on a body and measure it: the library entry point of ``gcdts drape``.

``drape_box_mesh(box, body)`` → :class:`DrapeResult` with the draped PLY-order vertices (cm, the
garment frame = body × 100 shifted by the y-shift rule, as ``gcdts.gcd.read_body`` reads it), the
quality report and ``ok``/``failures``. A drape that misses a gate is returned with its reasons;
the caller decides (batch commands record it as a failed sample and keep nothing).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from gcdts.drape.boxmesh import BoxMesh
from gcdts.drape.intersect import self_crossings
from gcdts.drape.metrics import BodySDF, DrapeQuality, measure
from gcdts.errors import GcdtsError, PatternError
from gcdts.pattern import pattern_edges
from gcdts.pattern.curves import panel_areas

log = logging.getLogger(__name__)


class DrapeError(GcdtsError):
    """A drape failed (solver error or a quality gate missed). ``details`` (quality, solver,
    seconds) travel with the error into the manifest."""

    details: dict | None = None

    def with_record(self, record: dict, seconds: dict | None = None) -> "DrapeError":
        self.details = {k: v for k, v in record.items() if k not in ("id", "stage")}
        if seconds:
            self.details["seconds"] = seconds
        return self

    def to_dict(self) -> dict:
        d = super().to_dict()
        if self.details:
            d["details"] = self.details
        return d


@dataclass
class DrapeResult:
    vertices: np.ndarray            # [N, 3] cm, PLY order (copies identical)
    quality: DrapeQuality
    seconds: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.quality.ok

    @property
    def failures(self) -> list[str]:
        return self.quality.failures


def rest_coordinates(box: BoxMesh) -> np.ndarray:
    """[N, 2] cm panel coordinates with every panel counter-clockwise (Style3D drops triangles of
    negative rest area; mirroring x is an isometry, so rest lengths and angles are unchanged)."""
    batch, rows = pattern_edges(box.pattern)
    areas = panel_areas(batch, rows)
    uv = np.array(box.uv2d, np.float64)
    for p, name in enumerate(box.panel_names):
        if areas[name] < 0:
            m = box.vertex_panel == p
            uv[m, 0] = -uv[m, 0]
    return uv


def drape_box_mesh(box: BoxMesh, body_vertices: np.ndarray, body_faces: np.ndarray, *,
                   config=None, sdf: BodySDF | None = None,
                   waist_level_cm: float | None = None,
                   coarse_cache: dict | None = None) -> DrapeResult:
    """Drape ``box`` on the body (``body_vertices`` [B, 3] cm in the garment frame).

    ``waist_level_cm``: the body's waist height (GarmentCode's ``_waist_level``, in the garment
    frame); estimated from the mesh when None. Bottoms' ``lower_interface`` ring is moved there.
    ``coarse_cache``: a dict shared by the attempts on one garment and body; a coarse stage
    with the same settings as an earlier one is taken from it instead of simulated again (the
    CPU drape is deterministic: ``coarse-vbd`` and ``limited-vbd`` share theirs).
    """
    from gcdts.drape.bodyprep import estimate_waist_level
    from gcdts.drape.newton_solver import NewtonConfig, simulate

    cfg = config or NewtonConfig()
    t0 = time.perf_counter()
    welded = box.welded_vertices / 100.0
    attach = box.labelled_vertices("lower_interface")
    rest = rest_coordinates(box) / 100.0
    waist = None
    if len(attach):
        waist = waist_level_cm if waist_level_cm is not None else estimate_waist_level(body_vertices)
    try:
        if cfg.coarse_spacing > 0:
            res, coarse_info = _coarse_then_fine(box, rest, attach, body_vertices, body_faces,
                                                 cfg, waist, coarse_cache)
        else:
            res = simulate(welded, box.welded_faces, rest, box.faces, body_vertices / 100.0,
                           body_faces, attach, cfg,
                           waist_height=None if waist is None else waist / 100.0)
            coarse_info = None
    except (ValueError, RuntimeError, PatternError) as exc:
        raise DrapeError(f"cloth solver failed: {exc}", sample=box.pattern.name) from exc
    t1 = time.perf_counter()
    out = res.positions[box.orig_id] * 100.0
    sdf = sdf or BodySDF(body_vertices, body_faces)
    quality = measure(out, box.faces, box.uv2d, box.orig_id, box.n_stitch_vertices, sdf,
                      float(np.min(body_vertices[:, 1])))
    if not res.settled:
        if cfg.settle_rule == "gcd":
            quality.fail("settle", f"did not settle in {res.frames} frames "
                         f"({100 * res.non_static:.1f}% of the vertices still moved more than "
                         f"{cfg.static_threshold_cm} cm in the last frame; GCD's static rule "
                         f"needs under {cfg.static_percent}%)")
        else:
            quality.fail("settle", f"did not settle in {res.frames} frames (95th-percentile "
                         f"speed {res.final_speed:.3f} m/s)")
    t2 = time.perf_counter()
    solver = {"name": f"newton-{cfg.solver}", "frames": res.frames, "settled": res.settled,
              "final_speed": res.final_speed, "non_static": (round(float(res.non_static), 5) if np.isfinite(res.non_static)
                             else None), "config": cfg.to_dict(),
              "n_vertices": int(len(welded)), "n_faces": int(len(box.faces)),
              "waist_level_cm": waist}
    if coarse_info is not None:
        solver["name"] = f"newton-{cfg.solver} coarse + newton-style3d settle"
        solver["coarse"] = coarse_info
    return DrapeResult(out, quality, {"simulate": round(t1 - t0, 3), "measure": round(t2 - t1, 3)},
                       solver)


# NewtonConfig fields that only the full-mesh settle of a coarse recipe reads: the coarse stage
# runs with their defaults (and its cached drape is shared across recipes that differ in them)
SETTLE_ONLY_FIELDS = ("self_contact", "self_contact_last", "style3d_contact_radius",
                      "late_soften_after", "late_soft_scale", "late_body_contact",
                      "late_body_radius", "late_broadphase_every", "late_substeps",
                      "late_iterations", "late_linear_iterations", "settle_iterations",
                      "settle_frames", "settle_substeps", "body_friction")
# of those, the fields only a late self-collision reads: a settle differing from an earlier one
# only in them starts its late phase where the earlier one ended (its settle is the same)
LATE_ONLY_FIELDS = ("self_contact", "self_contact_last", "style3d_contact_radius",
                    "late_soften_after", "late_soft_scale", "late_body_contact",
                    "late_body_radius", "late_broadphase_every", "late_substeps",
                    "late_iterations", "late_linear_iterations")


def _coarse_stage(box: BoxMesh, body_vertices: np.ndarray, body_faces: np.ndarray, cfg,
                  waist_cm: float | None, cache: dict | None = None):
    """The coarse stage of a coarse recipe: ``box``'s pattern draped at ``cfg.coarse_spacing``
    with ``cfg.solver`` and carried to ``box`` (welded vertices, m). Returns (coarse box mesh, its
    SimResult, cache key, whether it came from ``cache``, the carried positions, their self
    crossings: the crossings the full-mesh settle starts with; recorded, the carried coarse folds
    make many of those a contact recipe untangles, rand_0BYYF4ET0T 571 of the settle's 1,325)."""
    from dataclasses import replace

    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.drape.newton_solver import NewtonConfig, simulate
    from gcdts.drape.transfer import transfer_positions

    bv = body_vertices / 100.0
    # the coarse stage is a schedule, not the acceptance: it stops by the speed test it was tuned
    # with (GCD's static rule there ran the tiered dress rand_ZQFHURJ27G 185 coarse frames instead
    # of ~70, 7x the time, for the same drape), and without self-contact (VBD's cloth contact on
    # the 3 cm mesh left the crossings of the final drape as they were at 3x the coarse time;
    # the coarse drape does carry some: rand_II3XMGEYXT / rand_0BYYF4ET0T 113 / 167 on the
    # 3 cm mesh, 433 / 571 carried to the full mesh, 1,028 / 1,325 after its settle)
    # (the settle's own settings reset, so recipes that differ only in the settle share it)
    defaults = NewtonConfig()
    ccfg = replace(cfg, coarse_spacing=0.0, strain_limit=0.0, settle_rule="p95",
                   **{name: getattr(defaults, name) for name in SETTLE_ONLY_FIELDS})
    if cfg.coarse_frames > 0:
        ccfg = replace(ccfg, max_frames=cfg.coarse_frames, min_frames=int(0.8 * cfg.coarse_frames))
    if cfg.coarse_damping >= 0:
        ccfg = replace(ccfg, damping=cfg.coarse_damping)
    key = (cfg.coarse_spacing, waist_cm, tuple(sorted(ccfg.to_dict().items())))
    reused = cache is not None and key in cache
    if reused:
        coarse, cres = cache[key]
    else:
        coarse = build_box_mesh(box.pattern, cfg.coarse_spacing, own_vertex=False)
        cres = simulate(coarse.welded_vertices / 100.0, coarse.welded_faces,
                        rest_coordinates(coarse) / 100.0, coarse.faces, bv, body_faces,
                        coarse.labelled_vertices("lower_interface"), ccfg,
                        waist_height=None if waist_cm is None else waist_cm / 100.0)
        if cache is not None:
            cache[key] = (coarse, cres)
    skey = ("start", key)
    if cache is not None and skey in cache:
        start, crossings = cache[skey]
    else:
        start = transfer_positions(coarse, cres.positions[coarse.orig_id], box)
        crossings = self_crossings(start * 100.0, box.welded_faces)
        if cache is not None:
            cache[skey] = (start, crossings)
    return coarse, cres, key, reused, start, crossings


def _coarse_then_fine(box: BoxMesh, rest: np.ndarray, attach: np.ndarray,
                      body_vertices: np.ndarray, body_faces: np.ndarray, cfg,
                      waist_cm: float | None, cache: dict | None = None):
    """Drape a box mesh of the same pattern at ``cfg.coarse_spacing`` with ``cfg.solver``, carry
    the result to ``box`` through the panels (:mod:`gcdts.drape.transfer`) and settle ``box``
    (rest coordinates ``rest`` m, waist ring ``attach``) there with Style3D for
    ``cfg.settle_frames`` (body at full size, no sewing, the waist held at the height the coarse
    drape left it: with a floor instead, dresses crept up the body; strain limiting in this
    settle only, the coarse mesh is carried over whatever its stretch). Returns (the settle's
    SimResult with the coarse frames added, a record of the coarse stage). ``cache``: see
    :func:`drape_box_mesh`."""
    from dataclasses import replace

    from gcdts.drape.newton_solver import NewtonConfig, simulate

    bv = body_vertices / 100.0
    defaults = NewtonConfig()
    coarse, cres, key, reused, start, start_crossings = _coarse_stage(
        box, body_vertices, body_faces, cfg, waist_cm, cache)
    settle = replace(cfg, solver="style3d", coarse_spacing=0.0, sew_frames=0, sew_gravity=1.0,
                     substeps=cfg.settle_substeps or cfg.substeps,
                     iterations=cfg.settle_iterations or cfg.iterations,
                     smooth_iterations=0, grow_start=0, grow_end=0, attach_floor_from=10**9,
                     attach_pull=0.0,
                     max_frames=cfg.settle_frames, min_frames=min(20, cfg.settle_frames))
    # contact-vbd's settle before its late self-collision is coarse-vbd's settle frame for
    # frame (same config but for the late phase's fields): it goes on from coarse-vbd's end
    # instead of simulating that settle again (simulate's ``resume``)
    late = settle.self_contact and settle.self_contact_last > 0
    skey = ("settle", key, tuple(sorted(replace(
        settle, **{name: getattr(defaults, name) for name in LATE_ONLY_FIELDS}).to_dict().items())))
    prior = cache.get(skey) if cache is not None and late else None
    res = simulate(start, box.welded_faces, rest, box.faces, bv, body_faces, attach, settle,
                   waist_height=None, resume=prior)
    if cache is not None and not settle.self_contact and res.velocities is not None:
        cache[skey] = replace(res)      # a copy: res.frames gets the coarse frames added below
    settle_resumed = prior is not None
    info = {"spacing_cm": cfg.coarse_spacing, "n_vertices": int(coarse.n_orig),
            "frames": cres.frames, "settled": cres.settled, "final_speed": cres.final_speed,
            "seconds": 0.0 if reused else round(cres.seconds, 3), "reused": reused,
            "settle_resumed": settle_resumed, "start_self_crossings": start_crossings}
    res.frames += cres.frames
    return res, info


# Recipes: NewtonConfig settings a drape is tried with, in order (DEFAULT_RECIPES), until one
# passes every gate. Figures for each: docs/benchmarks.md (Draping); passes on 100 GCD designs
# in the default chain: coarse-vbd 53, limited-vbd 16, staged 3, soft-vbd 5, snap 5 (82).
# - coarse-vbd: Newton's VBD solver on a 3 cm box mesh of the same pattern (staged sewing, a
#   floor), carried to the full mesh and settled there with Style3D: flared skirts swing down
#   and fold instead of standing off as cones. Tried first; no strain limiting, which makes
#   garments tighter than their body worse (GCD's pants samples).
# - limited-vbd: coarse-vbd with strain limiting in the full-mesh settle (NewtonConfig's
#   default; gcdts.drape.strain): stretch the contact left in one place spreads to the slack
#   cloth beside it. It shares coarse-vbd's coarse drape (drape_box_mesh's coarse_cache).
# - staged (NewtonConfig's defaults): staged sewing with Style3D on the full mesh.
# - soft-vbd: limited-vbd on a 2 cm box mesh with a tenth of the bending stiffness (GCD's own
#   simulator uses a "very soft fabric" bending setting): folds small enough for a flared
#   skirt to hang closer to the legs; about twice coarse-vbd's time, so a fallback for
#   resting failures only.
# - hang-vbd (not in the default chain; `--recipes` adds it): soft-vbd with a coarse stage five
#   times less damped and up to 300 frames long (at least 240): flared skirts that were still
#   creeping inward when the other recipes stopped hang closer to the body, as GCD's do (a
#   gored dress's skirt 10.3 -> 7.1 cm from the body in the 3 cm stage; GCD's own sim 5.2 cm);
#   about three times soft-vbd's time.
# - contact-vbd (second in the default chain, for self intersections and body crossings): coarse-vbd whose
#   full-mesh settle, once static (or at its cap), goes on with Style3D's cloth self-collision
#   (1.5 mm contact radius) for at most 200 frames, until static again by GCD's rule (at least
#   10). It shares coarse-vbd's coarse drape, and its settle before the collision is
#   coarse-vbd's settle frame for frame, so after a coarse-vbd attempt it goes on from that
#   attempt's end state (simulate's resume; the same drape bit for bit, rand_0BYYF4ET0T) and
#   costs only its late frames. The crossings GCD's self filter counts arise in
#   that settle (synth_7_00104: coarse drape 0, carried to the full mesh 0, after the settle
#   843). Measured on GCD designs that failed for self crossings (docs/draping.md): 3913 -> 13,
#   1644 -> 16, 1234 -> 0 crossings, at +45 to +75 s; the last one then passed every gate, the
#   other two still moved (7-10% of vertices) at the 80-frame cap. Turning the collision on
#   jolts the garment (rand_1CD3YYRON6: 97% of the vertices move in that frame, median 0.49 cm,
#   as thousands of crossings are untangled) and it takes 100+ frames to come to rest again:
#   with 200 frames (and the settle's Coulomb friction) that design passes every gate after 119
#   (80: 6.5-8.9% still moving at the cap). Self-collision through the
#   whole settle (the earlier contact-vbd) cut crossings as much at ~9x the settle's time and
#   left a third of the vertices moving; a 3 mm radius, or a collision-free tail after it, left
#   more moving (the crossings came back within 10 frames without it).
#   After 60 frames of it the contact and untangling stiffnesses drop to a tenth
#   (late_soften_after): Style3D's untangling pushes with a fixed force while a crossing lasts,
#   and at full strength kept whole garments moving (rand_0BYYF4ET0T: 14.5% still moving after
#   200 frames; softened it is static 87 late frames in, 382 crossings, passing every gate;
#   docs/draping.md "The late self-collision's jolt").
#   Its solve also holds the cloth off the body (late_body_contact 0.5): the cloth contact
#   pushed layers caught between arm and torso into the body, our projection after the step
#   pushed them back out, and they slid down the gap, stretched across the arm; solved together,
#   the layers part along the body. The three designs it had left with body crossings tried
#   (rand_00YONAPXZE 71 -> 10, rand_1CD3YYRON6 39 -> 0, rand_34PN3WYU4G 49 -> 7) then passed
#   every gate, self crossings 13 / 14 / 2 (docs/draping.md). For that it is tried for body
#   crossings too.
# - contact-plain-vbd (third, for self intersections): contact-vbd without the body contact in
#   its solve (the body left to the projection after each step; contact-vbd before it had the
#   body contact). Garments differ in which of the two comes to rest: on the first 14 of the 100
#   designs, contact-vbd passed 8 of the 10 it was tried on, this one 6, together all 10
#   (rand_1LVXR8X01T and rand_2HXLUWKM2G pass only without the body contact). It resumes
#   coarse-vbd's settle too, so it costs its late frames only.
# - The coarse recipes' full-mesh settle runs 2 substeps a frame (settle_substeps; 5 before),
#   and so does the contact recipes' late self-collision (late_substeps), its broad phase once a
#   frame (late_broadphase_every): Style3D is implicit, so the longer step is stable, damps
#   more and comes to rest in fewer frames; the broad phase's candidate lists (pairs within
#   4.5 mm for contact at 3 mm) hold for a frame at a settling garment's speeds. Side by side
#   with 5 substeps (tools/bench_drape.py variants, 4 GCD designs): the settle 2.0-4.2x faster,
#   the late phase 1.9-2.9x, the same designs passing; rand_0O9URARTRE, not at rest after 200
#   late frames at 5, is at rest after 69. On the 100 designs: median 91 -> 46 s, 94 -> 93 pass
#   (docs/benchmarks.md).
# - Fewer Style3D non-linear iterations a substep (4 before; at 2 substeps a frame the implicit
#   step stays stable, and a frame costs about its iterations): the coarse recipes' settle 2
#   (settle_iterations), the contact recipes' late phase 1 (late_iterations). Side by side
#   (tools/bench_drape.py variants, 6 GCD designs, every one passing in every variant): the
#   late phase at 1 / 2 / 4 iterations 9-26 / 12-29 / 13-43 s; the settle at 2 against 4
#   1.5-5 s less a design, at 1 against 2 no clear gain (-2 to +1 s). contact-fine-vbd keeps 4
#   in its late phase (Newton's schedule, for the garments the others leave moving).
# - contact-fine-vbd (fourth, for self intersections): contact-vbd's late self-collision at
#   Newton's own schedule, 5 substeps a frame and the broad phase every substep (the late phase
#   before the fewer substeps above), for the garments the two faster contact recipes leave
#   moving at their cap: of the four such losses of the 100-design run tried
#   (tools/bench_drape.py variants), rand_3F83YWFDRI and rand_UDXAH0PZDZ come to rest and pass
#   every gate (rand_DSFACBRTWX 2.2% and rand_8E20IU2H9F 33% of the vertices still moving), at
#   ~200-270 s of late phase each. It resumes coarse-vbd's settle too.
# - snap: the seams close at once, the body grows back over frames 10-60, the waist is held at
#   its height; fewer edges near rest length, but its abrupt closing crumples some flared panels
#   the others leave standing off the body.
SNAP_SEWING = {"sew_frames": 0, "sew_gravity": 1.0, "grow_start": 10, "grow_end": 60,
               "attach_floor_from": 10_000}
COARSE_VBD = {"solver": "vbd", "coarse_spacing": 3.0, "floor": True, "strain_limit": 0.0,
              "body_friction": 0.5, "settle_substeps": 2, "settle_iterations": 2}
LIMITED_VBD = {**COARSE_VBD, "strain_limit": 0.05}      # NewtonConfig's default
SOFT_VBD = {**LIMITED_VBD, "coarse_spacing": 2.0, "bend_ke": 0.1}
HANG_VBD = {**SOFT_VBD, "coarse_frames": 300, "coarse_damping": 0.01}
CONTACT_VBD = {**COARSE_VBD, "self_contact": True, "self_contact_last": 200,
               "style3d_contact_radius": 0.0015, "late_soften_after": 60,
               "late_body_contact": 0.5, "late_substeps": 2, "late_broadphase_every": 2,
               "late_iterations": 1}
CONTACT_PLAIN_VBD = {**CONTACT_VBD, "late_body_contact": 0.0}
CONTACT_FINE_VBD = {**CONTACT_VBD, "late_substeps": 5, "late_broadphase_every": 1,
                    "late_iterations": 4}
RECIPES = {"staged": {}, "snap": SNAP_SEWING, "coarse-vbd": COARSE_VBD,
           "limited-vbd": LIMITED_VBD, "soft-vbd": SOFT_VBD, "hang-vbd": HANG_VBD,
           "contact-vbd": CONTACT_VBD, "contact-plain-vbd": CONTACT_PLAIN_VBD,
           "contact-fine-vbd": CONTACT_FINE_VBD}
# hang-vbd is not in the default chain: it brought the 12 resting failures of the 100-design
# run 0.7-4.9 cm closer to the body than coarse-vbd's coarse stage but none under the gate
# (docs/benchmarks.md), at 4-10 min each
DEFAULT_RECIPES = ("coarse-vbd", "contact-vbd", "contact-plain-vbd", "contact-fine-vbd",
                   "limited-vbd", "staged", "soft-vbd", "snap")
# As a fallback, a recipe is tried only when the first drape made missed a gate of a kind it can
# fix (the kind each missed gate records, DrapeQuality.failure_kinds; an attempt that raised
# counts as "other"). Only the first drape's kinds count: the fallbacks were measured on what
# coarse-vbd missed, and a fallback's own misses sent the chain on to recipes for gates the
# garment had passed (rand_0BYYF4ET0T: coarse-vbd missed only "self", contact-vbd added "body"
# and "settle", and four more recipes ran, 463 s in all, none passing). Measured on 100 GCD designs after a failed coarse-vbd attempt
# (docs/benchmarks.md): staged rescued 6 of 24 stretch failures and 1 of 2 unsettled drapes,
# none of 21 resting failures; snap rescued 5 of 21 resting failures and none of 18 stretch
# failures; strain limiting rescued stretch failures (limited-vbd 16 of 26 tried), the
# softer, finer soft-vbd resting ones (5 of 22).
# Since the resting gate was dropped (issue 16), soft-vbd, snap and hang-vbd, measured on resting
# failures, are tried for drapes that fell and (soft-vbd, snap: a different start, not yet
# measured on such failures) for body crossings, after contact-vbd, which is tried for "self"
# and (since its solve holds the cloth off the body) "body".
RECIPE_TARGETS = {
    "coarse-vbd": {"blew up", "seam", "inside", "stretch", "body", "self", "fell", "settle",
                   "other"},
    "limited-vbd": {"blew up", "seam", "inside", "stretch", "settle", "other"},
    "staged": {"blew up", "seam", "inside", "stretch", "settle", "other"},
    "soft-vbd": {"fell", "body"},
    "snap": {"fell", "body"},
    "hang-vbd": {"fell"},
    "contact-vbd": {"self", "body"},
    "contact-plain-vbd": {"self"},
    "contact-fine-vbd": {"self"},
}


def failure_message(result: DrapeResult) -> str:
    """The error of a drape that missed a gate: the kept drape's misses (the first drape made,
    when every recipe missed), then, when later recipes ran, what each attempt missed, so a
    garment whose fallbacks got past the first drape's miss does not read as if they had not
    (``rand_8E20IU2H9F``: coarse-vbd's 7,228 self crossings, then contact-vbd down to 184 but
    not at rest)."""
    msg = "quality gates missed: " + "; ".join(result.failures)
    attempts = (result.solver or {}).get("attempts") or []
    if len(attempts) > 1:
        msg += " (attempts: " + ", ".join(
            f"{a['recipe']} missed {'/'.join(a.get('failure_kinds') or ['nothing'])}"
            for a in attempts) + ")"
    return msg


def check_recipes(names) -> list[str]:
    """Validate recipe names (a list, or a comma-separated string) → list; ValueError naming the
    unknown ones."""
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = list(names)
    bad = [n for n in names if n not in RECIPES]
    if bad or not names:
        raise ValueError(f"unknown drape recipe(s) {', '.join(bad) or '(none given)'}; "
                         f"known: {', '.join(RECIPES)}")
    return names


def recipe_options(payload: dict) -> dict:
    """The ``drape_with_recipes`` options a worker payload carries (``solver`` overrides,
    ``fallback``, ``recipes``), with their defaults."""
    return {"overrides": payload.get("solver", {}), "fallback": payload.get("fallback", True),
            "recipes": payload.get("recipes", DEFAULT_RECIPES)}


def drape_with_recipes(box: BoxMesh, body_vertices: np.ndarray, body_faces: np.ndarray, *,
                       overrides: dict | None = None, fallback: bool = True,
                       recipes=DEFAULT_RECIPES, sdf: BodySDF | None = None,
                       waist_level_cm: float | None = None) -> DrapeResult:
    """Drape with the first of ``recipes``, then (when ``fallback`` is on) with each further
    recipe whose ``RECIPE_TARGETS`` include a kind of gate the first drape made missed (or
    "other" for attempts that raised before it), until one passes every gate; returns that result, else the first drape made. An attempt that raises
    :class:`DrapeError` (solver error, a coarse mesh that cannot be triangulated) is recorded and
    the next recipe runs; when every attempt raised, the first error is raised.

    ``overrides``: NewtonConfig fields applied to every recipe (a recipe's own fields win).
    ``result.solver`` names the ``recipe`` kept and lists every ``attempts`` entry (recipe,
    failures, seconds), so a kept drape says which recipe made it and what failed before it.
    """
    from gcdts.drape.newton_solver import NewtonConfig

    names = check_recipes(recipes)
    if not fallback:
        names = names[:1]
    attempts, results, errors = [], [], []
    sdf = sdf or BodySDF(body_vertices, body_faces)
    coarse_cache: dict = {}
    missed: set[str] = set()
    for k, name in enumerate(names):
        if k > 0 and not (missed & RECIPE_TARGETS[name]):
            log.debug("recipe %s skipped: it targets none of the gates missed (%s)", name,
                      ", ".join(sorted(missed)))
            continue
        cfg = NewtonConfig(**{**(overrides or {}), **RECIPES[name]})
        log.info("drape attempt %d: recipe %s", len(attempts) + 1, name)
        try:
            r = drape_box_mesh(box, body_vertices, body_faces, config=cfg, sdf=sdf,
                               waist_level_cm=waist_level_cm, coarse_cache=coarse_cache)
        except DrapeError as exc:
            # e.g. the 3 cm box mesh of coarse-vbd cannot be triangulated: the next recipe runs
            log.info("recipe %s raised: %s", name, exc)
            errors.append(exc)
            attempts.append({"recipe": name, "ok": False, "failures": [str(exc)],
                             "failure_kinds": ["other"], "error": True})
            missed.add("other")
            continue
        attempts.append({"recipe": name, "ok": r.ok, "failures": list(r.failures),
                         "failure_kinds": list(r.quality.failure_kinds),
                         "frames": r.solver["frames"], "seconds": r.seconds.get("simulate"),
                         # every attempt's figures, so a fallback's effect is on record (e.g.
                         # the self crossings before and after contact-vbd)
                         "body_crossings": r.quality.body_crossings,
                         "self_crossings": r.quality.self_crossings,
                         "median_body_cm": round(float(r.quality.median_body_cm), 4),
                         "stretch_ok_fraction": round(float(r.quality.stretch_ok_fraction), 5)})
        results.append((len(attempts) - 1, r))
        log.info("recipe %s: %s (%d frames, %.1f s)", name,
                 "every gate passed" if r.ok else "missed " + "; ".join(r.failures),
                 r.solver["frames"], r.seconds.get("simulate") or 0.0)
        if r.ok:
            break
        if len(results) == 1:
            missed |= set(r.quality.failure_kinds)
    if not results:
        raise errors[0]
    i, kept = results[-1] if results[-1][1].ok else results[0]
    kept.solver["recipe"] = attempts[i]["recipe"]
    kept.solver["attempts"] = attempts
    kept.seconds = {"simulate": round(sum(r.seconds.get("simulate", 0.0) for _, r in results), 3),
                    "measure": round(sum(r.seconds.get("measure", 0.0) for _, r in results), 3)}
    return kept
