"""The package against the CLI's own outputs on the embedded data (issue 23)."""

import os

import numpy as np
import pytest

import markerskin as ms

HEAD = ms.asset("assets/LeePerrySmith.glb")
CORR = ms.asset("assets/correspondences/LeePerrySmith.toml")
TAKE = ms.asset("assets/takes/CheeksMoCap.trc")


def test_the_embedded_data_is_read_from_the_package_not_the_source_tree():
    package = os.path.dirname(os.path.abspath(ms.__file__))
    assert str(HEAD).startswith(package), HEAD
    assert os.path.exists(HEAD)
    for licence in ["LeePerrySmith_License.txt", "ATTRIBUTION.md"]:
        assert os.path.exists(ms.asset(f"assets/{licence}"))


def test_a_take_reads_as_numpy(cli, tmp_path):
    take = ms.read_take(TAKE)
    assert take.positions.shape == (take.frames, len(take.labels), 3)
    assert take.positions.dtype == np.float64
    assert take.rate_hz == 60.0
    # Written back and read by the CLI's reader, the same samples (metres, NaN missing).
    take.save(tmp_path / "again.trc")
    again = ms.read_take(tmp_path / "again.trc")
    np.testing.assert_allclose(again.positions, take.positions, atol=1e-9, equal_nan=True)


def test_clean_equals_the_cli(cli, tmp_path):
    raw = ms.read_take(ms.asset("assets/takes/NoseMoCap.trc"))
    clean, head, report = ms.clean(raw, "animface41")
    assert head is not None and head.rotations.shape == (clean.frames, 4)
    assert report["markers_in"] == 41
    cli("clean", ms.asset("assets/takes/NoseMoCap.trc"), "--markerset", "animface41", "-o", tmp_path / "c.trc")
    theirs = ms.read_take(tmp_path / "c.trc")
    assert theirs.labels == clean.labels
    # The TRC keeps 5 decimals of millimetres.
    np.testing.assert_allclose(theirs.positions, clean.positions, atol=1e-7, equal_nan=True)


def test_deform_on_the_cpu_equals_animate_cpu_positions(cli, tmp_path):
    mesh = ms.load_mesh(HEAD)
    raw = ms.read_take(TAKE)
    take, head, r, b = ms.prepare(mesh, raw, CORR)
    frames = list(range(0, take.frames, 10))
    ours = ms.Engine(mesh, b, r, gpu=False).deform(take, frames=frames, head_track=head)
    assert ours.shape == (len(frames), mesh.vertex_count, 3) and ours.dtype == np.float32
    cli("animate", "--mesh", HEAD, "--take", TAKE, "--correspondence", CORR, "--cpu", "--every", 10,
        "--no-wrinkles", "--positions", tmp_path / "p.npy", "-o", tmp_path / "a.glb")
    theirs = np.load(tmp_path / "p.npy")
    assert theirs.shape == ours.shape
    scale = np.abs(theirs).max()
    assert np.abs(ours - theirs).max() <= 1e-6 * scale


def test_saved_stages_load_and_the_cli_takes_them(cli, tmp_path):
    mesh = ms.load_mesh(HEAD)
    take = ms.read_take(TAKE)
    r = ms.retarget(take, mesh, CORR, kernel="multiquadric")
    b = ms.bind(mesh, r, method="natural-neighbour")
    r.save(tmp_path / "r.json")
    b.save(tmp_path / "b.bin")
    assert ms.Retarget.load(tmp_path / "r.json").markers == r.markers
    assert ms.Binding.load(tmp_path / "b.bin").method == "natural-neighbour"
    cli("animate", "--mesh", HEAD, "--take", TAKE, "--correspondence", CORR, "--cpu", "--every", 200,
        "--no-wrinkles", "--retarget", tmp_path / "r.json", "--binding", tmp_path / "b.bin",
        "-o", tmp_path / "a.glb")


def test_the_gpu_path_agrees_with_the_cpu(gpu_required):
    mesh = ms.load_mesh(HEAD)
    take, head, r, b = ms.prepare(mesh, ms.read_take(TAKE), CORR)
    try:
        gpu = ms.Engine(mesh, b, r, gpu=True)
    except ms.MarkerskinError as e:
        if gpu_required:
            raise
        pytest.skip(f"no GPU adapter: {e}")
    frames = [0, 100, 400]
    a = gpu.deform(take, frames=frames, head_track=head)
    c = ms.Engine(mesh, b, r, gpu=False).deform(take, frames=frames, head_track=head)
    assert np.abs(a - c).max() <= 1e-5 * np.abs(c).max()
    (p, n) = gpu.deform(take, frames=[0], normals=True)
    assert p.shape == n.shape and np.allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-4)


def test_errors_are_one_line_exceptions_that_name_the_file(tmp_path):
    with pytest.raises(ms.MarkerskinError, match="missing.trc"):
        ms.read_take(tmp_path / "missing.trc")
    bad = tmp_path / "bad.trc"
    bad.write_text("PathFileType\t4\t(X/Y/Z)\tbad.trc\nnot a header\n")
    with pytest.raises(ms.MarkerskinError) as e:
        ms.read_take(bad)
    assert "bad.trc" in str(e.value) and "\n" not in str(e.value)
    mesh = ms.load_mesh(HEAD)
    r = ms.retarget(ms.read_take(TAKE), mesh, CORR)
    with pytest.raises(ms.MarkerskinError, match="method 'voodoo'"):
        ms.bind(mesh, r, method="voodoo")
    # An invalid option names the stage and the field, for matching without the wording.
    with pytest.raises(ms.MarkerskinError) as e:
        ms.bind(mesh, r, k=0)
    assert (e.value.input, e.value.field) == ("bind", "k")
    assert e.value.__class__.field is None
    # A file's bad content names the file as the input and where in it as the field.
    assert e.value.__class__.input is None
    with pytest.raises(ms.MarkerskinError) as e:
        ms.read_take(bad)
    assert e.value.input is not None and "bad.trc" in e.value.input
    # The deformation refuses what the command line refuses: no NaN or negative amplification,
    # no negative frame (this module's error, not Python's overflow).
    engine = ms.Engine(mesh, ms.bind(mesh, r), r, gpu=False)
    take = ms.read_take(TAKE)
    for amplify in [float("nan"), float("inf"), -1.0]:
        with pytest.raises(ms.MarkerskinError) as e:
            engine.deform(take, frames=[0], amplify=amplify)
        assert (e.value.input, e.value.field) == ("deform", "amplify")
    with pytest.raises(ms.MarkerskinError, match="frames: -1"):
        engine.deform(take, frames=[-1])
    # More influences than markers is refused by name, not an abort on the allocation.
    with pytest.raises(ms.MarkerskinError) as e:
        ms.bind(mesh, r, k=10**6, method="gauss")
    assert (e.value.input, e.value.field) == ("bind", "k")
    # A head track of another take (another length) is refused, not played past its end.
    _, short_track, _ = ms.clean(ms.read_take(ms.asset("assets/takes/NoseMoCap.trc")), "animface41")
    with pytest.raises(ms.MarkerskinError) as e:
        engine.deform(take, frames=[0], head_track=short_track)
    assert e.value.field == "head_track"


def test_one_engine_serves_several_threads():
    from concurrent.futures import ThreadPoolExecutor

    mesh = ms.load_mesh(HEAD)
    take, track, r, b = ms.prepare(mesh, ms.read_take(TAKE), CORR)
    engine = ms.Engine(mesh, b, r, gpu=False)
    alone = engine.deform(take, frames=[0, 700], head_track=track)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: engine.deform(take, frames=[0, 700], head_track=track), range(8)))
    for got in results:
        np.testing.assert_array_equal(got, alone)


def test_render_experiment_writes_a_manifest(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(f"""
name = "tiny"
[[meshes]]
name = "lee"
mesh = "{HEAD}"
correspondence = "{CORR}"
[[takes]]
name = "cheeks"
take = "{TAKE}"
seconds = [2.0, 2.2]
[conditions]
method = ["biharmonic"]
amplify = [1.0, 1.5]
wrinkles = [false]
head_motion = [true]
morph = ["none"]
[render]
width = 64
height = 48
fps = 10
video = false
""")
    done = ms.render_experiment(spec, tmp_path / "out", gpu=False)
    assert len(done) == 2
    assert (tmp_path / "out" / "manifest.csv").exists()
    assert ms.render_experiment(spec, tmp_path / "out", shard="1/2", gpu=False) == []
