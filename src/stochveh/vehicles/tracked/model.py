"""The ``tracked_half`` template: a tracked half-vehicle on rigid ground or deformable soil.

Thesis Chapters 5 and 7: hull; five road wheels on trailing arms with torsion bars; one support
roller; an idler on a pivot arm with a preloaded linear spring tensioner; a toothed drive
sprocket with a prescribed speed ramp; a chain of single-pin shoes linked by compliant bushings
(Eqs. 5.1-5.2); penalty contacts with friction between shoes and rolling elements, teeth and
pins, and shoes and the ground (Eq. 5.3); on soft soil the ground forces come from the soil
library (Bekker Eq. 2.8, repetitive loading Eqs. 2.12-2.13, Janosi-Hanamoto Eq. 2.10).

A run: assemble (wrap the chain, :mod:`.assembly`), settle to static equilibrium with the drive
locked (the thesis's run "begins at rest after a series of equilibrium analyses", §7.2), then
drive the sprocket with the cubic speed ramp from t = 0. Equations, assumptions, parameters and
validation: docs/tracked.md; the integrator and force elements: :mod:`.kernels`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...engine.guard import raise_for_status
from ...engine.sampling import sample_path
from ...engine.stepping import plan_steps
from ...errors import ModelError, SpecError
from ...params import ParameterTree
from ...units import to_si
from ..base import Channel, RunResult, VehicleTemplate, register_template
from . import assembly as A
from . import kernels as K

#: every parameter the template reads: path -> (SI unit, meaning)
PARAMETERS: dict[str, tuple[str, str]] = {
    "track.shoes": ("1", "number of shoes in the chain (whole number)"),
    "shoe.mass": ("kg", "mass of one shoe"),
    "shoe.inertia": ("kg*m^2", "pitch inertia of one shoe about its centre of mass"),
    "shoe.pitch": ("m", "pin-to-pin distance"),
    "shoe.width": ("m", "shoe width, Bekker's b (Eq. 2.8) and the ground-face width"),
    "shoe.pin_radius": ("m", "radius of the pin circle the sprocket teeth engage"),
    "shoe.inner_face.height": ("m", "inner (wheel-side) face above the pin line"),
    "shoe.inner_face.length": ("m", "length of the inner face along the shoe"),
    "shoe.ground_face.depth": ("m", "ground face (grouser tips) below the pin line"),
    "shoe.ground_face.length": ("m", "length of the ground face along the shoe"),
    "shoe.ground_face.points": ("1", "sample points of the ground face per shoe (whole number)"),
    "bushing.stiffness_longitudinal": ("N/m", "K along the shoe (Eq. 5.2)"),
    "bushing.stiffness_normal": ("N/m", "K normal to the shoe (Eq. 5.2)"),
    "bushing.damping_longitudinal": ("N*s/m", "C along the shoe (Eq. 5.2)"),
    "bushing.damping_normal": ("N*s/m", "C normal to the shoe (Eq. 5.2)"),
    "bushing.torsional_stiffness": ("N*m/rad", "K_0 about the pin axis (Eq. 5.2)"),
    "bushing.torsional_damping": ("N*m*s/rad", "C_0 about the pin axis (Eq. 5.2)"),
    "bushing.zero_torque_angle": ("rad", "relative angle of neighbouring shoes at zero torque (Theta, Fig. 5.9)"),
    "hull.mass": ("kg", "half-hull mass without the running gear listed here"),
    "hull.inertia": ("kg*m^2", "half-hull pitch inertia about its centre of mass"),
    "hull.cg_x": ("m", "hull centre of mass, x in the hull frame (origin: sprocket axle)"),
    "hull.cg_z": ("m", "hull centre of mass, z in the hull frame"),
    "sprocket.teeth": ("1", "number of teeth (whole number)"),
    "sprocket.mass": ("kg", "sprocket mass (carried by the hull)"),
    "sprocket.inertia": ("kg*m^2", "sprocket polar inertia"),
    "sprocket.addendum_radius": ("m", "tooth-tip radius R_a"),
    "sprocket.tooth_radius": ("m", "radius r_t of the circular tooth (flanks and rounded tip), centred at R_a - r_t"),
    "road_wheel.radius": ("m", "road wheel radius"),
    "road_wheel.mass": ("kg", "road wheel mass"),
    "road_wheel.inertia": ("kg*m^2", "road wheel spin inertia"),
    "road_arm.mass": ("kg", "trailing arm mass"),
    "road_arm.inertia": ("kg*m^2", "trailing arm pitch inertia about its centre of mass"),
    "road_arm.cg_fraction": ("1", "arm centre of mass as a fraction of the pivot-to-axle distance"),
    "road_arm.length": ("m", "pivot-to-axle distance"),
    "road_arm.design_angle": ("rad", "arm angle below the horizontal at design height (wheel trails the pivot)"),
    "road_arm.pivot_x": ("m", "arm pivots, x in the hull frame (5 values, front to rear)"),
    "road_arm.pivot_z": ("m", "arm pivots, z in the hull frame"),
    "torsion_bar.rate": ("N*m/rad", "torsion bar rate"),
    "torsion_bar.damping": ("N*m*s/rad", "rotary damping of the arm"),
    "torsion_bar.preload": ("N*m", "torsion bar torque at the design angle (pushing the wheel down)"),
    "shock_absorber.damping": ("N*m*s/rad", "hydraulic shock absorber of each road-wheel station as a rotary damper "
                               "at the arm pivot (5 values, front to rear; 0 = no shock absorber)"),
    "idler.radius": ("m", "idler radius"),
    "idler.mass": ("kg", "idler mass"),
    "idler.inertia": ("kg*m^2", "idler spin inertia"),
    "idler_arm.mass": ("kg", "idler pivot arm mass"),
    "idler_arm.inertia": ("kg*m^2", "idler pivot arm inertia about its centre of mass"),
    "idler_arm.length": ("m", "pivot-to-idler-axle distance"),
    "idler_arm.pivot_x": ("m", "idler arm pivot, x in the hull frame"),
    "idler_arm.pivot_z": ("m", "idler arm pivot, z in the hull frame"),
    "tensioner.hull_x": ("m", "tensioner spring seat on the hull, x in the hull frame"),
    "tensioner.hull_z": ("m", "tensioner spring seat on the hull, z in the hull frame"),
    "tensioner.preload": ("N", "tensioner force at the assembled length"),
    "tensioner.rate": ("N/m", "tensioner spring rate"),
    "tensioner.damping": ("N*s/m", "tensioner damping"),
    "roller.x": ("m", "support roller axle, x in the hull frame"),
    "roller.z": ("m", "support roller axle, z in the hull frame"),
    "roller.radius": ("m", "support roller radius"),
    "roller.mass": ("kg", "support roller mass (carried by the hull)"),
    "roller.inertia": ("kg*m^2", "support roller spin inertia"),
    "joint.stiffness": ("N/m", "stiffness of the compliant revolute joints (road arms, idler arm)"),
    "joint.damping": ("N*s/m", "damping of the compliant revolute joints"),
}
for _set, _extra in (("wheel", ("friction", "friction_velocity")), ("sprocket", ("friction", "friction_velocity")),
                     ("ground", ("tangential_stiffness", "tangential_damping"))):
    _who = {"wheel": "shoe inner face vs road wheels, idler and roller", "sprocket": "sprocket teeth vs shoe pins",
            "ground": "shoe ground face vs rigid ground (per shoe)"}[_set]
    PARAMETERS[f"contact.{_set}.stiffness"] = ("N/m^e", f"K of Eq. 5.3, {_who}")
    PARAMETERS[f"contact.{_set}.exponent"] = ("1", f"e of Eq. 5.3, {_who}")
    PARAMETERS[f"contact.{_set}.damping"] = ("N*s/m", f"c_max of Eq. 5.3, {_who}")
    PARAMETERS[f"contact.{_set}.penetration"] = ("m", f"d_max of Eq. 5.3, {_who}")
    if _set == "ground":
        PARAMETERS["contact.ground.tangential_stiffness"] = ("N/m", "tangential (stick) stiffness per shoe, rigid ground")
        PARAMETERS["contact.ground.tangential_damping"] = ("N*s/m", "tangential damping per shoe, rigid ground")
    else:
        PARAMETERS[f"contact.{_set}.friction"] = ("1", f"Coulomb coefficient, {_who}")
        PARAMETERS[f"contact.{_set}.friction_velocity"] = ("m/s", f"smoothing speed of Coulomb friction, {_who}")

_POSITIVE = (
    "track.shoes", "shoe.mass", "shoe.inertia", "shoe.pitch", "shoe.width", "shoe.pin_radius",
    "shoe.inner_face.height", "shoe.inner_face.length", "shoe.ground_face.length", "shoe.ground_face.points",
    "bushing.stiffness_longitudinal", "bushing.stiffness_normal", "hull.mass", "hull.inertia", "sprocket.teeth",
    "sprocket.inertia", "sprocket.addendum_radius", "sprocket.tooth_radius", "road_wheel.radius",
    "road_wheel.mass", "road_wheel.inertia", "road_arm.mass", "road_arm.inertia", "road_arm.length", "idler.radius",
    "idler.mass", "idler.inertia", "idler_arm.mass", "idler_arm.inertia", "idler_arm.length", "tensioner.rate",
    "roller.radius", "roller.inertia", "joint.stiffness", "contact.wheel.stiffness", "contact.wheel.exponent",
    "contact.wheel.penetration", "contact.wheel.friction_velocity", "contact.sprocket.stiffness",
    "contact.sprocket.exponent", "contact.sprocket.penetration", "contact.sprocket.friction_velocity",
    "contact.ground.stiffness", "contact.ground.exponent", "contact.ground.penetration",
    "contact.ground.tangential_stiffness",
)
_NONNEGATIVE = (
    "shoe.ground_face.depth", "bushing.damping_longitudinal", "bushing.damping_normal",
    "bushing.torsional_stiffness", "bushing.torsional_damping", "sprocket.mass", "roller.mass",
    "road_arm.cg_fraction", "torsion_bar.rate", "torsion_bar.damping", "shock_absorber.damping",
    "tensioner.preload", "tensioner.damping",
    "joint.damping", "contact.wheel.damping", "contact.wheel.friction", "contact.sprocket.damping",
    "contact.sprocket.friction", "contact.ground.damping", "contact.ground.tangential_damping",
)

CHANNELS: list[Channel] = [
    Channel("hull_velocity", "m/s", "forward (x) velocity of the hull centre of mass"),
    Channel("hull_x", "m", "forward position of the hull centre of mass"),
    Channel("hull_z", "m", "height of the hull centre of mass"),
    Channel("hull_pitch", "rad", "hull pitch angle, ISO 8855 (positive nose down)"),
    Channel("hull_velocity_z", "m/s", "vertical velocity of the hull centre of mass"),
    Channel("sprocket_speed", "rad/s", "sprocket speed relative to the hull, forward drive positive"),
    Channel("sprocket_torque", "N*m", "drive torque on the sprocket, forward drive positive"),
    Channel("tensioner_force", "N", "tensioner spring force, compression positive"),
    Channel("span_tension_top_front", "N", "chain tension in the top span sprocket-roller"),
    Channel("span_tension_top_rear", "N", "chain tension in the top span roller-idler"),
    Channel("span_tension_bottom_front", "N", "chain tension in the span road wheel 1-sprocket"),
    Channel("span_tension_bottom_rear", "N", "chain tension in the span idler-road wheel 5"),
    *[Channel(f"road_arm_angle_{k + 1}", "rad", f"road arm {k + 1} rotation from design, + = wheel up") for k in range(5)],
    Channel("idler_arm_angle", "rad", "idler arm rotation from its assembled angle, counter-clockwise"),
    Channel("shoe_bushing_force_x", "N", "selected shoe: lagging bushing force along the shoe (shoe frame)"),
    Channel("shoe_bushing_force_z", "N", "selected shoe: lagging bushing force normal to the shoe (shoe frame)"),
    Channel("shoe_bushing_force", "N", "selected shoe: magnitude of the lagging bushing force"),
    Channel("shoe_sinkage", "m", "selected shoe: depth of its ground-face centre below the undisturbed surface (>= 0)"),
    Channel("shoe_ground_force_normal", "N", "selected shoe: vertical ground force"),
    Channel("shoe_ground_force_tractive", "N", "selected shoe: horizontal ground force, forward positive"),
    Channel("ground_force_normal", "N", "total vertical ground (soil) force on the track"),
    Channel("ground_force_tractive", "N", "total horizontal ground (soil) force on the track, forward positive"),
    Channel("ground_force_shear", "N", "horizontal part of the tangential ground forces on the track (soil shear: "
            "the gross thrust of Eq. 2.11), forward positive; ground_force_tractive minus the normal forces' part"),
    *[Channel(f"road_arm_joint_force_{ax}_{k + 1}", "N",
              f"road arm {k + 1}: force of the arm on the hull at its pivot, {what} (hull axes)")
      for k in range(5) for ax, what in (("x", "forward"), ("z", "upward"))],
]
assert len(CHANNELS) == K.NCH

_STATUS_REASONS = {
    K.STATUS_CHAIN_BROKEN: f"a track bushing stretched beyond {A.CHAIN_BREAK_DEFLECTION} m (the chain came apart)",
    K.STATUS_ROLLOVER: "the hull pitched beyond 1.2 rad",
}

#: largest omega_max * dt accepted (symplectic Euler is stable up to 2 for a linear oscillator;
#: the margin covers the stiffening of the penalty contacts)
MAX_OMEGA_DT = 1.0

_GROUND_MODES = {"none": 0, "rigid": 1, "soil": 2}


@register_template
class TrackedHalf(VehicleTemplate):
    """Tracked half-vehicle: 73-shoe compliant chain, trailing-arm suspension, soft soil (thesis Ch. 5, 7)."""

    def report_sections(self, study_dir, fig_dir) -> list[dict]:
        """The thesis's Chapter 7 figures (Figs. 7.4-7.7, 7.9-7.11) and the shoe-bushing fatigue
        study over the runs (thesis §7.3 future work) for the study report."""
        import html as _html

        from .figures import thesis_figures

        res = thesis_figures(study_dir, fig_dir)
        rows = "".join(f"<tr><td>{_html.escape(k)}</td><td>{v:.6g}</td></tr>" for k, v in res["summary"].items())
        imgs = "".join(f'<img src="figures/{p.name}" alt="{_html.escape(p.stem)}">' for p in res["files"])
        text = ("<p>Counterparts of thesis Figs. 7.4-7.7 and 7.9-7.11: forward velocity and the selected shoe's "
                "lagging-bushing force over the ensemble; acceleration window 0-1.5 s, quasi-steady window 3-5 s "
                "(SI units). See docs/tracked.md for how these compare with the thesis's findings.</p>")
        out = [{"title": "Tracked vehicle: thesis Chapter 7 figures",
                "html": text + f"<table class='kv'>{rows}</table>" + imgs}]
        out.append(self._fatigue_section(study_dir, fig_dir))
        return out

    def _fatigue_section(self, study_dir, fig_dir) -> dict:
        """Rainflow + Miner damage of the selected shoe's lagging-bushing force per run, its
        distribution over the runs and its drivers among the design factors."""
        import html as _html
        from pathlib import Path

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ... import open_study
        from .figures import bushing_fatigue

        title = "Tracked vehicle: shoe-bushing fatigue over the runs"
        ds = open_study(study_dir)
        if "shoe_bushing_force" not in ds or ds.sizes.get("time", 1) < 3:
            return {"title": title, "html": "<p><em>No bushing-force history in this study.</em></p>"}
        r_pin = float(self.nominal("high_mobility_half")["shoe.pin_radius"])
        try:
            fr = bushing_fatigue(ds, r_pin)
        except SpecError as exc:
            return {"title": title, "html": f"<p><em>{_html.escape(str(exc))}</em></p>"}
        res, damage = fr["fatigue"], fr["damage"]
        d = res["damage"].values
        fig_dir = Path(fig_dir)
        fig_dir.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.hist(d / np.median(d) if np.median(d) > 0 else d, bins=min(12, max(3, d.size // 2)))
        ax.set(xlabel="Miner damage per run / median", ylabel="runs",
               title=f"Shoe-bushing damage over {d.size} runs (5 s each)")
        fig.tight_layout()
        fig.savefig(fig_dir / "tracked_bushing_damage.png", dpi=100)
        plt.close(fig)
        cov = float(np.std(d, ddof=1) / np.mean(d)) if d.size > 1 and np.mean(d) > 0 else float("nan")
        kv = [("runs", d.size), ("rainflow cycles per run (median)", float(np.median(res["n_cycles"].values))),
              ("damage per run: median", float(np.median(d))), ("mean", float(np.mean(d))),
              ("min", float(np.min(d))), ("max", float(np.max(d))), ("coefficient of variation", cov),
              ("max / min", float(np.max(d) / np.min(d)) if np.min(d) > 0 else float("inf")),
              ("largest stress range [Pa] (max over runs)", float(np.max(res["max_range"].values))),
              ("5 s repeats to failure, worst run", 1.0 / float(np.max(d)) if np.max(d) > 0 else float("inf"))]
        rows = "".join(f"<tr><td>{_html.escape(k)}</td><td>{v:.6g}</td></tr>" for k, v in kv)
        parts = [f"<p>Thesis §7.3 left \"a stress cycle analysis ... for all 26 simulations\" as future work. "
                 f"Here: rainflow counting (ASTM E1049-85) of the selected shoe's lagging-bushing force magnitude, "
                 f"converted to the pin's shear stress ({_html.escape(res.attrs['transfer'])}), Palmgren-Miner "
                 f"damage with {_html.escape(res.attrs['sn_curve'])}; {_html.escape(res.attrs['excluded'])}. "
                 f"The bushing's rubber has no public S-N data: compare runs, not absolute lives.</p>",
                 f"<table class='kv'>{rows}</table>", '<img src="figures/tracked_bushing_damage.png" '
                 'alt="tracked_bushing_damage">']
        drv = fr["drivers"]
        if drv is not None:
            hdr = "<tr><th>factor</th><th>Spearman</th><th>SRRC</th><th>SRRC 95 % interval</th></tr>"
            body = ""
            srrc = drv["value"].sel(measure="srrc").values
            order = np.argsort(-np.abs(np.nan_to_num(srrc)))
            for k in order:
                f = str(drv["factor"].values[k])
                body += (f"<tr><td>{_html.escape(f)}</td><td>{float(drv['value'].sel(measure='spearman', factor=f)):.3f}</td>"
                         f"<td>{float(srrc[k]):.3f}</td><td>[{float(drv['low'].sel(measure='srrc', factor=f)):.3f}, "
                         f"{float(drv['high'].sel(measure='srrc', factor=f)):.3f}]</td></tr>")
            r2 = float(drv["r2"].sel(measure="srrc"))
            parts.append(f"<p>Which soil parameters drive the damage: rank correlation and standardised rank "
                         f"regression coefficients (SRRC, bootstrap intervals) of the per-run damage against the "
                         f"design factors; rank-regression R² = {r2:.2f}.</p><table>{hdr}{body}</table>")
        return {"title": title, "html": "".join(parts)}

    def analysis_channels(self, params: ParameterTree | None) -> list[str] | None:
        """Report defaults: mobility (hull velocity), the thesis's bushing force, the drive torque
        and the front road arm's vertical joint load (the most loaded suspension joint)."""
        return ["hull_velocity", "shoe_bushing_force", "sprocket_torque", "road_arm_joint_force_z_1"]

    name = "tracked_half"
    description = "Tracked half-vehicle: compliant shoe chain, torsion-bar road arms, idler tensioner, sprocket drive, soft soil"
    scenario_defaults: dict[str, Any] = {
        "duration": "5 s",  # simulated time after settling (thesis §7.1: 5 s)
        "sprocket_speed": "270 deg/s",  # sprocket speed target (thesis §7.2)
        "ramp_time": "1 s",  # cubic ramp 0 -> target (reached at 1.0 s, thesis §7.2)
        "output_rate": "500 Hz",  # channels sampled at this rate on [0, duration]
        "dt": "0.1 ms",  # integration step upper bound (shortened to divide the output interval)
        "settle_time": "1 s",  # settling phase before t = 0 (drive locked, damped)
        "settle_damping": "20 1/s",  # mass-proportional damping rate of the settling phase
        "selected_shoe": 0,  # shoe whose lagging bushing, sinkage and ground forces are output
        "ground": "terrain",  # "terrain" (soil when terrain.soil is set, else rigid), "rigid", "soil", "none"
        "start": "0 m",  # x of the sprocket axle at t = 0 (before settling)
        "drawbar_pull": "0 N",  # constant backward force on the hull (validation of traction)
        "ground_spacing": "0.01 m",  # sampling of a rigid terrain's height along x
    }
    positive_paths = _POSITIVE
    nonnegative_paths = _NONNEGATIVE

    # -- contract ---------------------------------------------------------------------------------
    def channels(self, params: ParameterTree) -> list[Channel]:
        return list(CHANNELS)

    def check(self, params: ParameterTree, file=None, prefix: str = "model") -> None:
        """Every parameter present and numeric, sign rules, whole-number counts."""
        for path, (unit, _meaning) in PARAMETERS.items():
            v = params.require(path, file, f"{prefix}.{path}")
            if path in ("road_arm.pivot_x", "shock_absorber.damping"):
                if not isinstance(v, tuple) or len(v) != A.N_ROAD_WHEELS or not all(
                        isinstance(a, (int, float)) and not isinstance(a, bool) for a in v):
                    raise SpecError(file, f"{prefix}.{path}", f"a list of {A.N_ROAD_WHEELS} values in {unit}", v)
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise SpecError(file, f"{prefix}.{path}", f"a number in {unit}", v)
        super().check(params, file, prefix)
        for path, lo in (("track.shoes", 8), ("sprocket.teeth", 5), ("shoe.ground_face.points", 1)):
            v = float(params[path])
            if v != round(v) or v < lo:
                raise SpecError(file, f"{prefix}.{path}", f"a whole number >= {lo}", v)
        if float(params["road_arm.cg_fraction"]) > 1.0:
            raise SpecError(file, f"{prefix}.road_arm.cg_fraction", "a fraction in [0, 1]", params["road_arm.cg_fraction"])
        if float(params["shoe.inner_face.length"]) > float(params["shoe.pitch"]):
            raise SpecError(file, f"{prefix}.shoe.inner_face.length", "at most the shoe pitch", params["shoe.inner_face.length"])
        pr = float(params["shoe.pitch"]) / (2.0 * math.sin(math.pi / float(params["sprocket.teeth"])))
        if not float(params["sprocket.addendum_radius"]) > pr:
            raise SpecError(file, f"{prefix}.sprocket.addendum_radius", f"more than the pitch radius {pr:.4g} m",
                            params["sprocket.addendum_radius"])
        # a seated pin (pitch circle, between two teeth) must clear both teeth
        teeth = float(params["sprocket.teeth"])
        r_t = float(params["sprocket.tooth_radius"])
        r_tc = float(params["sprocket.addendum_radius"]) - r_t
        gap = math.sqrt(pr * pr + r_tc * r_tc - 2.0 * pr * r_tc * math.cos(math.pi / teeth)) - r_t - float(params["shoe.pin_radius"])
        if not (r_tc > 0 and gap > 0):
            raise SpecError(file, f"{prefix}.sprocket.tooth_radius", "a tooth that leaves room for a seated pin "
                            f"(clearance {gap:.3g} m)", r_t)

    def check_terrain_kind(self, scenario: ParameterTree, kind: str, file=None) -> None:
        """``ground = "soil"`` needs a terrain that carries soil (only the ``soil`` kind does)."""
        if dict(scenario or {}).get("ground") == "soil" and kind != "soil":
            raise SpecError(file, "scenario.ground", f"'terrain', 'rigid' or 'none' on terrain kind {kind!r} (it has "
                            "no soil; soil needs [terrain] kind = \"soil\")", "soil")

    def check_scenario(self, params: ParameterTree, scenario: ParameterTree, file=None) -> None:
        """What a run checks before integrating: scenario values, the step plan, the explicit step
        against the highest natural frequency of these parameters, the selected shoe."""
        try:
            sc = self.scenario_values(scenario)
            plan = plan_steps(sc["duration"], sc["dt"], sc["output_rate"])
        except SpecError as exc:
            raise exc.at(file) from None
        w = stiffest_frequency(params)
        if w["max"] * plan.dt > MAX_OMEGA_DT:
            raise SpecError(file, "scenario.dt", f"a step <= {MAX_OMEGA_DT / w['max']:.3g} s for this vehicle (highest "
                            f"natural frequency {w['max']:.4g} rad/s, omega dt <= {MAX_OMEGA_DT})", plan.dt)
        shoes = int(float(params["track.shoes"]))
        if sc["selected_shoe"] >= shoes:
            raise SpecError(file, "scenario.selected_shoe", f"a shoe index < {shoes} (track.shoes)", sc["selected_shoe"])

    def travel_length(self, params: ParameterTree, scenario: ParameterTree) -> float:
        sc = self.scenario_values(scenario)
        pitch_speed = pitch_speed_of(params, sc["sprocket_speed"])
        return abs(sc["start"]) + pitch_speed * sc["duration"] + 10.0

    def simulate(self, params: ParameterTree, scenario: ParameterTree, terrain, seed: np.random.SeedSequence) -> RunResult:
        """Settle, then drive the sprocket over ``terrain``; deterministic (``seed`` unused)."""
        self.check(params)
        sc = self.scenario_values(scenario)
        run = prepare_run(params, sc, terrain)
        return run.execute()

    # -- helpers --------------------------------------------------------------------------------------
    def scenario_values(self, scenario: ParameterTree | dict | None) -> dict[str, Any]:
        """SI scenario values with defaults filled in; bad values raise :class:`SpecError`."""
        given = dict(scenario or {})
        unknown = sorted(set(given) - set(self.scenario_defaults))
        if unknown:
            raise SpecError(None, f"scenario.{unknown[0]}", f"one of {', '.join(self.scenario_defaults)}", unknown[0])
        out: dict[str, Any] = {}
        for key, default in self.scenario_defaults.items():
            v = given.get(key, default)
            if key == "ground":
                if v not in ("terrain", "rigid", "soil", "none"):
                    raise SpecError(None, "scenario.ground", "'terrain', 'rigid', 'soil' or 'none'", v)
                out[key] = v
            elif key == "selected_shoe":
                if isinstance(v, bool) or not isinstance(v, (int, float)) or v != round(v) or v < 0:
                    raise SpecError(None, "scenario.selected_shoe", "a shoe index (whole number >= 0)", v)
                out[key] = int(v)
            else:
                unit = default.split(" ", 1)[1]
                out[key] = to_si(v, unit, key=f"scenario.{key}")
        for key in ("output_rate", "dt", "duration"):
            if not out[key] > 0:
                raise SpecError(None, f"scenario.{key}", "a positive value", out[key])
        for key in ("settle_time", "settle_damping", "ramp_time", "ground_spacing"):
            if out[key] < 0 or (key == "ground_spacing" and out[key] == 0):
                raise SpecError(None, f"scenario.{key}", "a value >= 0" if key != "ground_spacing" else "> 0", out[key])
        return out


def pitch_speed_of(params: ParameterTree, sprocket_speed: float) -> float:
    """Mean chain speed [m/s] at sprocket speed ``sprocket_speed`` [rad/s]: one pitch per tooth,
    v = N_teeth * p * omega / (2 pi) (the no-slip speed of the vehicle over rigid ground)."""
    return float(params["sprocket.teeth"]) * float(params["shoe.pitch"]) * sprocket_speed / (2.0 * math.pi)


def stiffest_frequency(params: ParameterTree) -> dict[str, float]:
    """Estimates of the highest natural frequencies [rad/s] that bound the explicit step.

    ``chain``: largest eigenvalue of a free straight chain of 12 shoes on their linear bushings
    (translations along and normal to the chain and rotations); ``contact``: a shoe on the
    linearised wheel or sprocket contact at 20 kN (a peak load of the nominal run) on top of its
    bushing mode; ``joint``: an arm on its compliant revolute joint.
    """
    m = float(params["shoe.mass"])
    inertia = float(params["shoe.inertia"])
    p = float(params["shoe.pitch"])
    kl = float(params["bushing.stiffness_longitudinal"])
    kn = float(params["bushing.stiffness_normal"])
    kr = float(params["bushing.torsional_stiffness"])
    n = 12
    kmat = np.zeros((3 * n, 3 * n))
    # linear bushing between shoe i (front pin +p/2) and i+1 (rear pin -p/2), straight chain along x
    for i in range(n - 1):
        j = i + 1
        # relative displacement r = (x_j - x_i, z_j - z_i - p/2 (th_j + th_i)), dth = th_j - th_i
        bx = np.zeros(3 * n)
        bx[3 * j] = 1.0
        bx[3 * i] = -1.0
        bz = np.zeros(3 * n)
        bz[3 * j + 1] = 1.0
        bz[3 * i + 1] = -1.0
        bz[3 * j + 2] = -0.5 * p
        bz[3 * i + 2] = -0.5 * p
        bt = np.zeros(3 * n)
        bt[3 * j + 2] = 1.0
        bt[3 * i + 2] = -1.0
        kmat += kl * np.outer(bx, bx) + kn * np.outer(bz, bz) + kr * np.outer(bt, bt)
    minv = np.tile([1.0 / m, 1.0 / m, 1.0 / inertia], n)
    w2 = np.linalg.eigvalsh(np.sqrt(minv)[:, None] * kmat * np.sqrt(minv)[None, :])
    chain = math.sqrt(max(float(w2.max()), 0.0))
    f_ref = 2.0e4
    k_lin = 0.0
    for c in ("wheel", "sprocket"):
        kc = float(params[f"contact.{c}.stiffness"])
        e = float(params[f"contact.{c}.exponent"])
        d = (f_ref / kc) ** (1.0 / e)
        k_lin = max(k_lin, e * kc * d ** (e - 1.0))
    contact = math.sqrt(chain * chain + k_lin / m)
    m_arm = float(params["road_arm.mass"]) + float(params["road_wheel.mass"])
    m_iarm = float(params["idler_arm.mass"]) + float(params["idler.mass"])
    joint = math.sqrt(float(params["joint.stiffness"]) / min(m_arm, m_iarm))
    return {"chain": chain, "contact": contact, "joint": joint, "max": max(chain, contact, joint)}


class PreparedRun:
    """An assembled model with its ground, ready to settle and drive (one run)."""

    def __init__(self, params: ParameterTree, sc: dict[str, Any], terrain, asm: A.Assembly, plan, gmode: int,
                 gz: np.ndarray, grid: tuple, soilv: np.ndarray):
        self.params = params
        self.sc = sc
        self.terrain = terrain
        self.asm = asm
        self.plan = plan
        self.gmode = gmode
        self.gz = gz
        self.keys, self.rows, self.info = grid
        self.soilv = soilv
        ns = asm.gear.n_shoes
        npt = ns * asm.gear.ground_points
        self.pshear = np.zeros((npt, 3))
        self.gtan = np.zeros(npt)
        self.step = 0
        self.settle_out: np.ndarray | None = None
        self.status = 0

    def _kernel(self, t0: float, n_out: int, substeps: int, settle: bool) -> np.ndarray:
        a = self.asm
        out = np.zeros((K.NCH, n_out))
        status, steps, self.keys, self.rows = K.run_tracked(
            a.prm, a.body, a.q, a.u, a.spin, a.circ, a.joint, a.spans, self.gz, self.keys, self.rows, self.info,
            self.soilv, self.pshear, self.gtan, float(t0), int(self.step), int(n_out), int(substeps),
            float(self.plan.dt), bool(settle), out)
        self.step += steps
        if status:
            t_fail = (t0 + steps * self.plan.dt) if not settle else -self.sc["settle_time"] + steps * self.plan.dt
            raise_for_status(status, t_fail, _STATUS_REASONS, "tracked_half")
        return out

    def settle(self) -> np.ndarray:
        """Damped settling with the drive locked; returns the settling channels (output rate)."""
        n = int(round(self.sc["settle_time"] * self.plan.output_rate))
        if n <= 0:
            self.settle_out = np.zeros((K.NCH, 0))
            return self.settle_out
        self.asm.prm[K.P_SETTLE] = self.sc["settle_damping"]
        self.settle_out = self._kernel(0.0, n + 1, self.plan.substeps, True)
        self.asm.prm[K.P_SETTLE] = 0.0
        return self.settle_out

    def drive(self, duration: float | None = None, t0: float = 0.0) -> np.ndarray:
        """Drive for ``duration`` (default: the scenario's) from drive time ``t0`` [s]; returns the
        channels (output rate, the first sample at ``t0``). Consecutive calls with ``t0`` = the
        previous end continue one run (the drive profile is evaluated at the true time)."""
        plan = self.plan if duration is None else plan_steps(duration, self.plan.dt, self.plan.output_rate)
        return self._kernel(float(t0), plan.n_out, plan.substeps, False)

    def execute(self) -> RunResult:
        import time as _time

        t_wall = _time.perf_counter()
        self.settle()
        settle_speed = float(np.max(np.abs(self.asm.u[:, :2]))) if self.settle_out.shape[1] else 0.0
        out = self.drive()
        wall = _time.perf_counter() - t_wall
        time = self.plan.time()
        channels = {c.name: out[i].copy() for i, c in enumerate(CHANNELS)}
        v_pitch = pitch_speed_of(self.params, self.sc["sprocket_speed"])
        tail = time >= max(time[-1] - 1.0, 0.5 * time[-1])
        v_steady = float(np.mean(channels["hull_velocity"][tail])) if tail.any() else float("nan")
        scalars = {
            "steady_velocity": v_steady,
            "pitch_speed": v_pitch,
            "steady_slip": (1.0 - v_steady / v_pitch) if v_pitch > 0 else float("nan"),
            "max_bushing_force": float(np.max(channels["shoe_bushing_force"])),
            "static_ground_force": float(channels["ground_force_normal"][0]),
            "settle_max_speed": settle_speed,
        }
        result = RunResult(time=time, channels=channels, scalars=scalars,
                           info={"dt": self.plan.dt, "substeps": self.plan.substeps, "ground": self.gmode,
                                 "idler_arm_angle": self.asm.idler_angle, "total_mass": self.asm.total_mass,
                                 "omega_max": self.info_omega, "wall_time": wall,
                                 "soil_elements": int(self.info[3]) if self.gmode == 2 else 0})
        result.check_finite()
        return result


def _soil_of(terrain):
    soil = getattr(terrain, "soil", None)
    return soil


def prepare_run(params: ParameterTree, sc: dict[str, Any], terrain) -> PreparedRun:
    """Assemble the model on ``terrain`` for the scenario values ``sc`` (from
    :meth:`TrackedHalf.scenario_values`) and pack the ground."""
    plan = plan_steps(sc["duration"], sc["dt"], sc["output_rate"])
    w = stiffest_frequency(params)
    if w["max"] * plan.dt > MAX_OMEGA_DT:
        raise SpecError(None, "scenario.dt", f"a step <= {MAX_OMEGA_DT / w['max']:.3g} s (highest natural frequency "
                        f"{w['max']:.4g} rad/s, omega dt <= {MAX_OMEGA_DT})", plan.dt)
    mode = sc["ground"]
    soil = _soil_of(terrain)
    if mode == "terrain":
        mode = "soil" if soil is not None else "rigid"
    if mode == "soil" and soil is None:
        raise SpecError(None, "scenario.ground", "'rigid' or 'none' for a terrain without soil (terrain.soil is None)", "soil")
    gmode = _GROUND_MODES[mode]
    x0 = sc["start"]
    # ground height under the assembled track
    if gmode == 2:
        from ...terrain.soil import new_grid, soil_vector

        soilv = soil_vector(soil)
        if hasattr(terrain, "new_grid"):
            grid = terrain.new_grid(4096)
        else:
            grid = new_grid(getattr(terrain, "element_size", 0.05),
                            float(np.asarray(terrain.height(np.array([x0]), np.array([0.0])))[0]), 4096)
        z_ground = float(grid[2][2])
        gz = np.zeros(2)
    else:
        from ...terrain.soil import NSOIL, new_grid

        soilv = np.zeros(NSOIL)
        grid = new_grid(0.05, 0.0, 1)
        z_ground = 0.0
        gz = np.zeros(2)
    asm = A.assemble(params, x_origin=x0)
    length_behind = float(asm.belt.xy[:, 0].min()) - 2.0
    if gmode == 1:
        reach = pitch_speed_of(params, sc["sprocket_speed"]) * sc["duration"] * 1.2 + 4.0
        path = sample_path(terrain, x0 + length_behind, reach - length_behind, sc["ground_spacing"])
        gz = np.ascontiguousarray(path.z)
        x_foot = asm.q[A.SHOE0:, 0]
        z_ground = float(np.max(np.interp(x_foot, path.stations(), gz)))
        asm.prm[K.P_GX0] = path.start
        asm.prm[K.P_GDX] = path.spacing
        mu = np.asarray(terrain.friction(np.array([x0]), np.array([0.0])), dtype=float).ravel()[0]
        asm.prm[K.P_MU] = float(mu)
    # lift the assembled model onto the ground (assembly put the lowest ground face at z = 0)
    asm.q[:, 1] += z_ground
    asm.hull_frame_origin = asm.hull_frame_origin + np.array([0.0, z_ground])
    asm.prm[K.P_GMODE] = gmode
    asm.prm[K.P_W_MAX] = sc["sprocket_speed"]
    asm.prm[K.P_RAMP] = sc["ramp_time"]
    asm.prm[K.P_DRAWBAR] = sc["drawbar_pull"]
    if sc["selected_shoe"] >= asm.gear.n_shoes:
        raise SpecError(None, "scenario.selected_shoe", f"a shoe index < {asm.gear.n_shoes}", sc["selected_shoe"])
    asm.prm[K.P_SEL] = sc["selected_shoe"]
    run = PreparedRun(params, sc, terrain, asm, plan, gmode, gz, grid, soilv)
    run.info_omega = w["max"]
    return run


__all__ = ["CHANNELS", "PARAMETERS", "TrackedHalf", "PreparedRun", "prepare_run", "pitch_speed_of",
           "stiffest_frequency", "ModelError"]
