"""Tests for railrig.report: schematic geometry, FRF numbers, modal reach, HTML and PDF.

References: the uniform-box inertia formula (Meriam & Kraige, Engineering Mechanics:
Dynamics, 7th ed., table D/4), the exact rotation of a rigid body for the small-rotation
kinematics, python-control's ``frequency_response`` as the FRF oracle, and symmetry for the
controllability verdict (a force at the centre of a symmetric beam cannot excite its pitch).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import railrig
import system_tools
from railrig import library
from railrig.analysis.modal import format_damping_ratio
from railrig.analysis.structure import structure_analysis
from railrig.cli import main
from railrig.errors import LabelError
from railrig.report import (
    available_sections,
    box_dimensions,
    build_report,
    build_scene,
    frequency_grid,
    modal_reach,
)
from railrig.report.analysis import frf_matrix
from railrig.report.geometry import body_motion, extreme_phase, point_motion
from railrig.report.html import json_for_script

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"


def symmetric_beam(c: float = 800.0) -> railrig.Model:
    """A rigid beam (bounce z, pitch ry) on two equal spring-dampers at x = ±1.2 m, a force
    and a displacement sensor at its centre: by symmetry pitch is neither excited nor seen."""
    doc = {
        "format": "railrig/1",
        "name": "symmetric-beam",
        "bodies": [{"name": "beam", "mass": 1000.0, "inertia": [100.0, 1500.0, 1500.0],
                    "position": [0.0, 0.0, 0.5], "dofs": ["z", "ry"]}],
        "elements": [
            {"name": "front", "body_i": "ground", "point_i": [1.2, 0.0, 0.0], "body_j": "beam",
             "point_j": [1.2, 0.0, 0.5], "axis": [0, 0, 1], "k": 2.0e5, "c": c},
            {"name": "rear", "body_i": "ground", "point_i": [-1.2, 0.0, 0.0], "body_j": "beam",
             "point_j": [-1.2, 0.0, 0.5], "axis": [0, 0, 1], "k": 2.0e5, "c": c},
        ],
        "inputs": [{"name": "F", "type": "force", "body": "beam", "point": [0.0, 0.0, 0.5],
                    "direction": [0, 0, 1]}],
        "outputs": [{"name": "z_mid", "type": "displacement", "body": "beam",
                     "point": [0.0, 0.0, 0.5], "direction": [0, 0, 1]},
                    {"name": "a_front", "type": "acceleration", "body": "beam",
                     "point": [1.2, 0.0, 0.5], "direction": [0, 0, 1]}],
    }
    return railrig.model_from_dict(doc)


# ------------------------------------------------------------------ geometry
def test_box_dimensions_recover_a_uniform_box():
    m, (a, b, c) = 1200.0, (4.0, 1.5, 0.6)
    inertia = np.diag([m * (b**2 + c**2) / 12, m * (a**2 + c**2) / 12, m * (a**2 + b**2) / 12])
    size, axes = box_dimensions(m, inertia)
    # exact algebra on O(1) numbers: a few ulps
    np.testing.assert_allclose(size, [a, b, c], rtol=1e-12)
    np.testing.assert_allclose(axes, np.eye(3), atol=1e-12)


def test_box_dimensions_follow_rotated_principal_axes():
    m, sides = 500.0, np.array([3.0, 1.0, 0.5])
    a, b, c = sides
    J0 = np.diag([m * (b**2 + c**2) / 12, m * (a**2 + c**2) / 12, m * (a**2 + b**2) / 12])
    R = sla.expm(np.cross(np.eye(3), [0.0, 0.0, 0.3]))  # 0.3 rad about z
    size, axes = box_dimensions(m, R @ J0 @ R.T)
    # eigh of a 3×3 with well-separated moments: ~1e-15 relative, 1e-10 leaves margin
    np.testing.assert_allclose(size, sides, rtol=1e-10)
    np.testing.assert_allclose(np.abs(axes @ R), np.eye(3), atol=1e-10)


def test_degenerate_inertia_gets_a_small_side_not_nan():
    # a thin rod along x: Ixx ≈ 0 violates nothing, but Iyy + Izz − Ixx > 0 only
    size, _ = box_dimensions(10.0, np.diag([1e-9, 10.0 * 4 / 12, 10.0 * 4 / 12]))
    assert np.all(np.isfinite(size)) and np.all(size > 0)
    assert size[0] == pytest.approx(2.0, rel=1e-6)  # √(6·(2·4/12·10 − 0)/10) = 2 m


def test_point_motion_is_the_first_order_rigid_rotation():
    # exact rotation R(θ) r − r differs from θ × r by O(|θ|²|r|): check the first order
    r = np.array([[2.0, -1.0, 0.5]])
    theta = np.array([0.01, -0.02, 0.015])
    motion = {"b": (np.array([0.1, 0.0, -0.2], complex), theta.astype(complex))}
    u = point_motion(motion, "b", np.zeros(3), r).real
    exact = np.array([0.1, 0.0, -0.2]) + (sla.expm(np.cross(np.eye(3), theta)) - np.eye(3)) @ r[0]
    assert np.max(np.abs(u[0] - exact)) < 2 * np.linalg.norm(theta) ** 2 * np.linalg.norm(r)


def test_extreme_phase_maximises_the_displayed_shape():
    model = railrig.load_model("coach-on-stand")
    modal = railrig.modal_analysis(model)
    scene = build_scene(model)
    for mode in modal.modes[:4]:
        motion = body_motion(model, modal.dofs, mode.shape * np.exp(0.7j))
        phi = extreme_phase(motion, scene)

        def size(p, motion=motion):
            return sum(np.sum((point_motion(motion, b.name, b.centre, b.corners)
                               * np.exp(1j * p)).real ** 2) for b in scene.bodies)

        grid = np.linspace(0, np.pi, 181)  # 1° steps: the sampled maximum is below
        assert size(phi) >= max(size(p) for p in grid) * (1 - 1e-12)


def test_scene_marks_actuators_at_base_points_and_point_sensors():
    model = railrig.load_model("coach-on-stand")
    scene = build_scene(model)
    assert len(scene.bodies) == len(model.bodies)
    assert len(scene.springs) == len(model.elements)
    # each of the 8 rig inputs moves the base point of one contact element
    assert sorted(m.name for m in scene.actuators) == sorted(i.name for i in model.inputs)
    contact = {e.body_j: e.point for e in model.elements if e.name.startswith("contact")}
    for m in scene.actuators:
        assert np.linalg.norm(m.point - np.asarray(contact[m.name])) < 0.05 * scene.extent
    assert {s.name for s in scene.sensors} == {o.name for o in model.outputs}


# ------------------------------------------------------------------ numbers
def test_frf_matches_python_control():
    control = pytest.importorskip("control")
    model = railrig.load_model("coach-on-stand")
    sys_ = railrig.state_space(model)
    outs = ["a_floor_front_z", "d_secondary_1L_z"]
    sub = sys_.select(inputs=["rig_z_1L"], outputs=outs)
    assert not sub.has_rate_feedthrough  # so that python-control's (A, B, C, D) is the system
    f = np.array([0.5, 1.08, 7.4, 60.0, 180.4])
    h = frf_matrix(sys_, f, ["rig_z_1L"], outs)
    ref = control.frequency_response(control.ss(sub.A, sub.B, sub.C, sub.D), 2 * np.pi * f)
    href = np.asarray(ref.complex).reshape(len(outs), 1, len(f))
    # at 180.4 Hz, inside a cluster of four wheelset modes with ζ = 0.002, rounding is
    # amplified ~1/ζ: eps · cond(V) / ζ ≈ 2e-16 · 1e6 / 2e-3 = 1e-7 (modal route); 1e-6 bound
    np.testing.assert_allclose(h, href, rtol=1e-6)


def test_frequency_grid_resolves_every_peak():
    modal = railrig.modal_analysis(railrig.load_model("coach-on-stand"))
    f = frequency_grid(modal)
    assert np.all(np.diff(f) > 0)
    for m in modal.modes:
        # a grid point within a quarter of the half-power bandwidth (2ζ f_n) of each peak
        width = 2 * max(m.damping_ratio, 1e-3) * m.natural_frequency_hz
        gap = np.min(np.abs(f - m.damped_frequency_hz))
        assert gap <= 0.25 * width + 1e-3 * m.damped_frequency_hz


def test_symmetric_beam_pitch_is_neither_excitable_nor_visible():
    model = symmetric_beam()
    modal = railrig.modal_analysis(model)
    reach = modal_reach(structure_analysis(model))
    pitch = [m.number for m in modal.modes if "pitch" in m.label]
    bounce = [m.number for m in modal.modes if "bounce" in m.label]
    assert len(pitch) == 1 and len(bounce) == 1
    # by symmetry w_pitchᴴ B = 0 exactly; in floating point it is rounding (≪ 1e-8)
    assert reach.uncontrollable == tuple(pitch)
    assert reach.controllability[pitch[0] - 1] < 1e-3 * reach.threshold
    # the front accelerometer sees pitch, so pitch is observable; bounce also
    assert reach.unobservable == ()
    assert reach.controllability[bounce[0] - 1] > 1e-3


def test_symmetric_beam_pitch_unobservable_from_centre_sensor():
    model = symmetric_beam()
    system = railrig.state_space(model).select(outputs=["z_mid"])
    modal = railrig.modal_analysis(system)
    reach = modal_reach(structure_analysis(system))
    pitch = [m.number for m in modal.modes if "pitch" in m.label]
    assert reach.unobservable == tuple(pitch)


# ------------------------------------------------------------------ HTML
class _Structure(HTMLParser):
    VOID = {"meta", "link", "br", "img", "input", "hr", "source", "col", "area", "base", "wbr"}

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.urls: list[str] = []
        self.ids: list[str] = []
        self.sections: list[str] = []
        self.text: list[str] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        a = dict(attrs)
        for key in ("src", "href", "action", "data", "poster"):
            if key in a and a[key] is not None:
                self.urls.append(a[key])
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "section":
            self.sections.append(a.get("data-section", ""))
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
            if tag in self.stack:
                while self.stack and self.stack.pop() != tag:
                    pass
        else:
            self.stack.pop()

    def handle_data(self, data):
        if self.stack and self.stack[-1] not in ("script", "style"):
            self.text.append(data)


def _parse(html: str) -> _Structure:
    p = _Structure()
    p.feed(html)
    p.close()
    return p


@pytest.mark.slow  # a few seconds per model (hydraulic stands: ~15 s on a loaded machine)
@pytest.mark.parametrize("name", library.names())
def test_report_for_each_library_model(name, tmp_path):
    model = railrig.load_model(name)
    report = build_report(model)
    path = report.write_html(tmp_path / f"{name}.html")
    html = path.read_text("utf-8")
    p = _parse(html)
    assert html.startswith("<!DOCTYPE html>")
    assert p.errors == [] and p.stack == []
    assert {"html", "head", "body", "title", "main", "section", "canvas"} <= p.tags
    assert len(p.ids) == len(set(p.ids)), "duplicate element ids"
    assert p.sections[:2] == ["summary", "model"]
    # self-contained: no attribute points anywhere (no http(s)://, no protocol-relative //)
    assert p.urls == [] or all(u.startswith("#") for u in p.urls), p.urls
    # … nor in the markup and styles outside the scripts (plotly.js itself holds URL strings
    # in its code, e.g. for its optional logo link, which the report switches off)
    markup = re.sub(r"<script\b[^>]*>.*?</script>", "", html, flags=re.S)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", markup)
    assert not re.search(r"url\(\s*['\"]?(https?:)?//", markup)
    assert "displaylogo: false" in html
    text = " ".join(p.text)
    modal = railrig.modal_analysis(railrig.state_space(model))
    for m in modal.modes:  # every number of the modal table, as printed there
        assert f"{m.natural_frequency_hz:.4f}" in text
        assert f"{m.damped_frequency_hz:.4f}" in text
        assert format_damping_ratio(m.damping_ratio, digits=4) in text
    for b in model.bodies:
        assert b.name in text
    if model.inputs and model.outputs:
        assert "frf" in p.sections and "frf0" in p.ids
    # the embedded data block parses and carries one animation per mode
    import json

    block = re.search(r'<script type="application/json" id="railrig-data">(.*?)</script>',
                      html, re.S)
    data = json.loads(block.group(1))
    assert [d["number"] for d in data["modes"]] == [m.number for m in modal.modes]
    assert len(data["scene"]["bodies"]) == len(model.bodies)


def test_summary_names_the_rigid_body_mode_instead_of_claiming_all_eigenvalues_negative(
        tmp_path):
    # the coach on its stand rolls freely about x: one rigid-body mode, a Jordan pair of zero
    # eigenvalues (numpy finds them ~1e-6 1/s, the next eigenvalue ~3 1/s; 1e-3 1/s separates
    # them with three decades either side)
    model = railrig.load_model("coach-on-stand")
    lam = np.linalg.eigvals(railrig.state_space(model).A)
    assert int(np.sum(np.abs(lam) < 1e-3)) == 2
    report = build_report(model, analyses=[])
    assert report.section("summary").data["stability"] == (
        "stable apart from 2 zero eigenvalue(s) (1 rigid-body mode(s))")
    html = report.write_html(tmp_path / "coach.html").read_text("utf-8")
    text = " ".join(_parse(html).text)
    assert "stable apart from 2 zero eigenvalue(s) (1 rigid-body mode(s))" in text
    assert "every eigenvalue has a negative real part" not in html


def test_report_sections_follow_analyses_and_channels():
    model = railrig.load_model("coach-on-stand")
    r = build_report(model, analyses=["frf"], channels=["rig_z_2R:a_floor_mid_z"])
    assert [s.name for s in r.sections] == ["summary", "model", "frf"]
    ch = r.section("frf").data["channels"]
    assert [(c["input"], c["output"]) for c in ch] == [("rig_z_2R", "a_floor_mid_z")]
    assert ch[0]["units"] == "m/s^2/m"


def test_report_errors_name_what_was_expected():
    model = railrig.load_model("coach-on-stand")
    with pytest.raises(LabelError, match=r"unknown analysis 'nonsense'; expected one of .*modes"):
        build_report(model, analyses=["nonsense"])
    with pytest.raises(LabelError, match=r"unknown input 'rig_z_9'; expected one of rig_z_1L"):
        build_report(model, channels=["rig_z_9:a_floor_mid_z"])
    with pytest.raises(LabelError, match=r"expected INPUT:OUTPUT"):
        build_report(model, channels=["rig_z_1L"])


def test_coach_without_inputs_has_no_frf_but_a_verdict():
    r = build_report(railrig.load_model("coach"))
    names = [s.name for s in r.sections]
    assert "frf" not in names and "controllability" in names
    assert r.section("controllability").data["uncontrollable"] == [
        m.number for m in r.context.modal.modes]


def test_json_block_cannot_close_its_script():
    text = json_for_script({"label": "</script><script>alert(1)</script> & more"})
    assert "</" not in text and "<" not in text and "&" not in text
    import json

    assert json.loads(text)["label"].startswith("</script>")


def test_sections_registry_lists_the_builtin_ones():
    names = list(available_sections())
    assert names[:5] == ["summary", "model", "modes", "frf", "controllability"]


# ------------------------------------------------------------------ PDF
@pytest.mark.slow  # ~20 pages of matplotlib plus pdftoppm: 10-30 s
def test_pdf_renders_to_non_empty_pages(tmp_path):
    system_tools.require("pdftoppm")
    from PIL import Image

    report = build_report(railrig.load_model("coach-on-stand"),
                          channels=["rig_z_1L:a_floor_front_z", "rig_z_1L:a_floor_rear_z"])
    pdf = report.write_pdf(tmp_path / "coach.pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-"
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(pdf), str(tmp_path / "page")],
                   check=True, timeout=120)
    pages = sorted(tmp_path.glob("page-*.png"))
    # summary, ≥1 model table, ≥1 mode table, 7 pages of 6 mode shapes, 1 FRF, 1 reach
    assert len(pages) >= 12
    ARTIFACTS.mkdir(exist_ok=True)
    for k, page in enumerate(pages):
        im = np.asarray(Image.open(page).convert("L"), dtype=float)
        ink = np.mean(im < 200)  # share of clearly non-white pixels
        assert ink > 0.003, f"page {k + 1} is (nearly) empty"
        if k < 3:
            shutil.copy(page, ARTIFACTS / f"report-pdf-page-{k + 1}.png")


# ------------------------------------------------------------------ CLI
def test_cli_report_writes_file_and_prints_the_mode_table(tmp_path, capsys):
    out = tmp_path / "coach-on-stand.html"
    assert main(["report", "coach-on-stand", "-o", str(out), "--analyses",
                 "modes,frf,controllability"]) == 0
    printed = capsys.readouterr().out
    assert str(out.resolve()) in printed
    assert "carbody bounce" in printed and "f_n [Hz]" in printed
    assert "cannot excite" in printed
    assert out.stat().st_size > 100_000  # plotly.js alone is megabytes


def test_cli_report_bad_input_exits_2_with_one_message(tmp_path, capsys):
    code = main(["report", "coach-on-stand", "-o", str(tmp_path / "x.html"),
                 "--channel", "rig_z_1L:nope"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "unknown output 'nope'" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x.html").exists()
    code = main(["report", "coach-on-stand", "-o", str(tmp_path / "missing" / "x.html")])
    assert code == 2 and "does not exist" in capsys.readouterr().err


def test_cli_list_analyses(capsys):
    assert main(["report", "wheelset", "--list-analyses"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^modes\s+default", out, re.M)
    assert re.search(r"^summary\s+always", out, re.M)


# ------------------------------------------------------------------ later analyses
def test_report_shows_the_measure_and_verdict_of_railrig_structure():
    model = railrig.load_model("coach-on-stand")
    system = railrig.state_space(model)
    res = structure_analysis(system)
    r = build_report(model, analyses=["controllability"])
    d = r.section("controllability").data
    numbered = {m.number: m for m in res.modes if m.number is not None}
    assert d["modes"] == sorted(numbered)
    # the bars are structure's own modal measures (one computation, no second threshold)
    for k, number in enumerate(d["modes"]):
        m = numbered[number]
        assert d["controllability"][k] == max(m.modal_controllability.values())
        assert d["observability"][k] == max(m.modal_observability.values())
        assert list(d["by_input"][k]) == [m.modal_controllability[i] for i in system.inputs]
    assert d["threshold"] == res.tol
    assert d["uncontrollable"] == [m.number for m in res.uncontrollable_modes
                                   if m.number is not None]
    assert d["unobservable"] == [m.number for m in res.unobservable_modes
                                 if m.number is not None]
    # on the stand every mode the inputs reach is seen, and every one they miss is missed by
    # the outputs too (vertical drive, symmetric sensors): only the co and ncno blocks
    assert d["kalman"]["dimensions"]["co"] + d["kalman"]["dimensions"]["ncno"] \
        == system.n_states


def test_comfort_section_only_when_requested_and_equal_to_running():
    running = pytest.importorskip("railrig.vehicle.running")
    from railrig.report.sections.comfort import COMFORT_SPEED, comfort_class

    model = railrig.load_model("coach-on-stand")
    assert "comfort" not in [s.name for s in build_report(model, analyses=["modes"]).sections]
    r = build_report(model, analyses=["comfort"])
    rows = {row["position"]: row for row in r.section("comfort").data["rows"]}
    direct = running.stand_comfort(model, COMFORT_SPEED, track_class=5, position="mid")
    # the same deterministic spectral computation: equal to the last bits
    assert rows["mid"]["N_MV"] == pytest.approx(direct.comfort.N_MV, rel=1e-12)
    html = r.to_html()
    assert f"{direct.comfort.N_MV:.3f}" in html and comfort_class(direct.comfort.N_MV) in html


def test_comfort_class_follows_the_en12299_scale():
    from railrig.report.sections.comfort import comfort_class

    # EN 12299:2009 N_MV classes: <1.5, 1.5-2.5, 2.5-3.5, 3.5-4.5, >=4.5
    assert [comfort_class(v) for v in (0.3, 1.4999, 1.5, 2.5, 3.5, 4.4999, 4.5, 9.0)] == [
        "very comfortable", "very comfortable", "comfortable", "medium", "uncomfortable",
        "uncomfortable", "very uncomfortable", "very uncomfortable"]


def test_comfort_section_skipped_for_a_vehicle_without_exciters():
    pytest.importorskip("railrig.vehicle.running")
    r = build_report(railrig.load_model("coach"), analyses=["comfort"])
    assert "comfort" not in [s.name for s in r.sections]


def test_scene_marks_actuators_declared_in_a_model_section():
    if "coach-hydraulic-stand" not in library.names():
        pytest.skip("no hydraulic stand in this library")
    model = railrig.load_model("coach-hydraulic-stand")
    acts = list(model.extensions["actuators"])
    scene = build_scene(model)
    assert sorted(m.name for m in scene.actuators) == sorted(a.name for a in acts)
    for m in scene.actuators:
        a = next(a for a in acts if a.name == m.name)
        np.testing.assert_array_equal(m.point, a.point)  # copied, not computed
        assert m.body == a.piston


# ------------------------------------------------------------------ sections "where run"
# References: railrig.analysis.stochastic / railrig.identification.modalid / railrig.diagnosis
# called directly (the
# section must show what the module returns), the report's own dense-solve FRF as an
# independent route to G_yy = H* G_uu Hᵀ, and the model's modal analysis for the identified
# frequencies.
STOCH_OUTPUTS = ("a_floor_front_z", "a_floor_mid_z", "a_floor_front_y", "d_secondary_1L_z")


@pytest.fixture(scope="module")
def coach_on_stand():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def running_report(coach_on_stand):
    return build_report(coach_on_stand, analyses=["stochastic"], speed=30.0, track_class=6,
                        channels=[f"rig_z_1L:{o}" for o in STOCH_OUTPUTS])


def test_stochastic_section_equals_output_psd_of_the_delayed_track(running_report,
                                                                   coach_on_stand):
    from railrig.analysis.stochastic import output_psd, track_delays
    from railrig.vehicle.track import track_psd_temporal

    d = running_report.section("stochastic").data
    assert d["speed"] == 30.0 and d["track_class"] == 6
    assert d["outputs"] == list(STOCH_OUTPUTS)
    f = d["frequency"]
    assert f[0] == pytest.approx(0.1) and f[-1] == pytest.approx(80.0)
    delays = track_delays(coach_on_stand, 30.0)
    ref = output_psd(coach_on_stand, lambda ff: track_psd_temporal(ff, 30.0, 6), f,
                     delays=delays, inputs=list(delays), outputs=list(STOCH_OUTPUTS))
    # same module, same grid: equal to rounding of the sum over directions (one here)
    np.testing.assert_allclose(d["psd"], ref.psd.values, rtol=1e-12, atol=0)
    np.testing.assert_allclose([r["rms"] for r in d["rows"]], ref.rms().values, rtol=1e-12)
    # independent route: H from the report's dense solve, S_uu of one profile delayed by τ_i
    # (rank one: G_yy = |Σ_i H_i e^{−j2πfτ_i}|² G_track); a few hundred solves of an 84×84
    # system agree with the module's FRF to ~1e-10 relative
    ins = list(delays)
    H = frf_matrix(running_report.context.system, f, ins, list(STOCH_OUTPUTS))
    tau = np.array([delays[i] for i in ins])
    G = np.einsum("oif,if->of", H, np.exp(-2j * np.pi * f[None, :] * tau[:, None]))
    S = np.abs(G) ** 2 * track_psd_temporal(f, 30.0, 6)
    reached = [r["reached"] for r in d["rows"]]
    np.testing.assert_allclose(d["psd"][reached], S[reached], rtol=1e-8)
    # the lateral floor acceleration is not reached by identical left/right profiles
    assert reached == [True, True, False, True]


def test_stochastic_section_html_shows_the_rms_table(running_report):
    from railrig.report.html import fmt

    html = running_report.to_html()
    p = _parse(html)
    assert "stochastic" in p.sections and "stoch0" in p.ids and "stoch1" in p.ids
    text = " ".join(p.text)
    for r in running_report.section("stochastic").data["rows"]:
        assert r["output"] in text
        if r["reached"]:
            assert fmt(r["rms"]) in text
    assert "not reached" in text and "30 m/s (108 km/h)" in text


def test_stochastic_section_for_a_model_without_exciters_says_why():
    r = build_report(railrig.load_model("wheelset"), analyses=["stochastic"])
    d = r.section("stochastic").data
    assert "no exciters" in d["reason"]
    assert "no exciters" in r.to_html()


@pytest.fixture(scope="module")
def ident_report(coach_on_stand):
    return build_report(coach_on_stand, analyses=["identification"])


def test_identification_default_run_identifies_the_carbody_modes(ident_report,
                                                                coach_on_stand):
    d = ident_report.section("identification").data
    assert d["source"] == "simulated" and d["exact"] is not None
    assert d["plan"]["excite"] == "rig_z_1L" and len(d["outputs"]) <= 4
    truth = {m.number: m for m in railrig.modal_analysis(coach_on_stand).modes}
    by_label = {r["label"]: r for r in d["modes"]}
    bounce = by_label["carbody bounce"]
    # 47 averages at 2 % noise: the bounce (B_r = 0.29 Hz, B_e = 0.026 Hz) comes out within
    # 1 % in frequency and 10 % in damping (docs/identification.md reports 0.4 % and 2 %
    # with a longer run)
    assert bounce["f_true"] == truth[bounce["mode"]].natural_frequency_hz
    assert abs(bounce["df"]) < 0.01 and abs(bounce["dz"]) < 0.1 and bounce["mac"] > 0.7
    # the estimate agrees with the exact discrete FRF where coherence is high: relative
    # error within 3 of its own predicted standard deviations (median; Bendat & Piersol)
    f = d["frequency"]
    band = (f >= d["band"][0]) & (f <= d["band"][1])
    H, E, eps = d["H"][..., band], d["exact"][..., band], d["error"][..., band]
    good = d["coherence"][..., band] > 0.9
    rel = np.abs(np.abs(H) - np.abs(E)) / (np.abs(E) * eps)
    assert good.sum() > 50 and np.median(rel[good]) < 3


def test_identification_from_a_recording_equals_modalid(ident_report, coach_on_stand,
                                                        tmp_path):
    from railrig.identification.modalid import compare_modes, identify_modes
    from railrig.identification.recordings import read_recording, write_recording
    from railrig.identification.spectral import estimate
    from railrig.report.sections.identification import identification_plan, simulated_recording

    ctx = ident_report.context
    rec = simulated_recording(ctx, identification_plan(ctx))
    path = tmp_path / "run.nc"
    write_recording(rec, path)
    r = build_report(coach_on_stand, recording=path)  # a recording implies the section
    d = r.section("identification").data
    assert d["source"] == "recording" and d["exact_what"].startswith("ZOH")
    ref = read_recording(path)
    n = ref.sizes["time"]
    nperseg = int(2 ** int(np.floor(np.log2(n // 16))))
    est = estimate(ref, nperseg=nperseg, estimator="H1")
    # the same computations on the same file: equal up to rounding (1e-12)
    np.testing.assert_allclose(d["H"], est["H"].values, rtol=1e-12)
    ident = identify_modes(est["H"], band=tuple(d["band"]), max_order=20)
    cmp = compare_modes(ident, coach_on_stand)
    np.testing.assert_allclose([m["f_id"] for m in d["modes"]],
                               cmp["natural_frequency_hz"].values, rtol=1e-12)
    np.testing.assert_allclose([m["mac"] for m in d["modes"]], cmp["mac"].values, rtol=1e-12)
    text = " ".join(_parse(r.to_html()).text)
    for m in d["modes"]:
        assert f"{m['f_id']:.4f}" in text and f"{m['f_true']:.4f}" in text


def test_identification_html_has_frfs_and_stability_diagram(ident_report):
    html = ident_report.to_html()
    p = _parse(html)
    assert p.errors == [] and "identification" in p.sections
    assert {"ident0", "stability"} <= set(p.ids) and len(p.ids) == len(set(p.ids))
    # plotly.js is embedded once, whatever the number of figures
    assert html.count("plotly.js v") == 1
    assert len(html) < 6_500_000  # plotly.js is ~4.7 MB; the data must stay well below it


@pytest.fixture(scope="module")
def diagnosis_files(coach_on_stand, tmp_path_factory):
    from railrig import diagnosis as D
    from railrig.diagnosis import features as F
    from railrig.diagnosis.faults import Fault, OperatingCondition, Scenario
    from railrig.identification.recordings import write_recording

    extra = F.corner_accelerometers(coach_on_stand, ["carbody", "bogie_1", "bogie_2"])
    over = [o.name for o in extra if "_over_" in o.name]
    frame = [o.name for o in extra if o.name.startswith("a_bogie")]
    fs = F.FeatureSet(channels=("a_floor_front_z", "a_floor_rear_z", *frame, *over),
                      bands=((0.5, 2.0), (2.0, 5.0), (5.0, 12.0)),
                      pairs=tuple(zip(frame, over, strict=True)), frequency_step_hz=0.05,
                      extra_outputs=extra)
    dampers = [f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]
    ds = D.build_dataset(coach_on_stand, candidates=dampers, n_conditions=5,
                         severities=(0.5,), healthy=2, seed=11, feature_set=fs)
    fz = D.FuzzyDiagnoser().fit(ds, coach_on_stand)
    root = tmp_path_factory.mktemp("diag")
    fz.save(root / "fz.json")
    cond = OperatingCondition(payload_kg=2000.0, speed_m_s=33.0, noise=0.02, seed=1)
    rec = F.simulate_run(coach_on_stand, Scenario((Fault(dampers[2], 0.3),), cond), fs,
                         duration_s=300.0, seed=2)
    write_recording(rec, root / "fault.nc")
    return fz, root / "fz.json", root / "fault.nc"


def test_diagnosis_section_equals_the_diagnoser(diagnosis_files, coach_on_stand):
    from railrig.identification.recordings import read_recording

    fz, model_file, rec_file = diagnosis_files
    r = build_report(coach_on_stand, analyses=["modes"], diagnoser=model_file,
                     recording=rec_file, payload=2000.0, speed=33.0)
    assert [s.name for s in r.sections] == ["summary", "model", "modes", "diagnosis"]
    d = r.section("diagnosis").data
    ref = fz.diagnose_recording(read_recording(rec_file), payload_kg=2000.0, speed_m_s=33.0)
    assert [s["label"] for s in d["suspects"]] == [s.label for s in ref.suspects]
    # the same diagnoser on the same recording: identical up to rounding (1e-12)
    np.testing.assert_allclose([s["confidence"] for s in d["suspects"]],
                               [s.confidence for s in ref.suspects], rtol=1e-12)
    conf = [s["confidence"] for s in d["suspects"]]
    assert conf == sorted(conf, reverse=True) and sum(conf) == pytest.approx(1, abs=1e-9)
    p = _parse(r.to_html())
    # a figure div must not take a section's id (plotly would draw into the section)
    assert len(p.ids) == len(set(p.ids)) and "diagnosis_bars" in p.ids
    text = " ".join(p.text)
    for s in ref.suspects:
        assert s.label in text and f"{s.confidence:.2f}" in text


def test_cli_report_diagnosis_and_bad_input(diagnosis_files, tmp_path, capsys):
    _, model_file, rec_file = diagnosis_files
    out = tmp_path / "d.html"
    assert main(["report", "coach-on-stand", "-o", str(out), "--analyses", "stochastic",
                 "--diagnoser", str(model_file), "--recording", str(rec_file), "--payload",
                 "2000", "--speed", "33", "--quiet"]) == 0
    p = _parse(out.read_text("utf-8"))
    assert p.sections == ["summary", "model", "stochastic", "diagnosis"]
    capsys.readouterr()
    cases = [(["--diagnoser", str(model_file)], "--diagnoser needs --recording"),
             (["--recording", str(tmp_path / "none.nc")], "no such file"),
             (["--diagnoser", str(model_file), "--recording", str(rec_file)],
              "give --payload KG and --speed M/S"),
             (["--track-class", "4", "--analyses", "stochastic"], "expected 5 or 6"),
             (["--speed", "-3", "--analyses", "stochastic"], "a speed must be finite and >= 0")]
    for extra, message in cases:
        assert main(["report", "coach-on-stand", "-o", str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1


@pytest.mark.slow  # three sections of matplotlib pages plus pdftoppm: ~15 s
def test_pdf_of_the_sections_where_run_renders(diagnosis_files, coach_on_stand, ident_report,
                                               tmp_path):
    system_tools.require("pdftoppm")
    from PIL import Image

    _, model_file, rec_file = diagnosis_files
    r = build_report(coach_on_stand, analyses=["stochastic", "identification"],
                     diagnoser=model_file, recording=rec_file, payload=2000.0, speed=33.0)
    names = [s.name for s in r.sections]
    assert names == ["summary", "model", "stochastic", "identification", "diagnosis"]
    # the fault recording has no measured excitation: identification says so
    assert "no channel of kind 'input'" in r.section("identification").data["reason"]
    pdf = r.write_pdf(tmp_path / "runs.pdf")
    p2 = ident_report.write_pdf(tmp_path / "ident.pdf")
    for doc, least in ((pdf, 8), (p2, 6)):
        subprocess.run(["pdftoppm", "-r", "40", "-png", str(doc), str(tmp_path / doc.stem)],
                       check=True, timeout=120)
        pages = sorted(tmp_path.glob(f"{doc.stem}-*.png"))
        assert len(pages) >= least
        for k, page in enumerate(pages):
            im = np.asarray(Image.open(page).convert("L"), dtype=float)
            assert np.mean(im < 200) > 0.003, f"{doc.name} page {k + 1} is (nearly) empty"
