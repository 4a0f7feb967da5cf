"""Output files: layout of particles.h5, atomic writes, reading a run back."""

import json
import os

import h5py
import numpy as np
import pytest

from isph_jax.io import RunWriter, atomic_path, read_run
from isph_jax.simulate import Frame


def _frame(t, n=5):
    rng = np.random.default_rng(int(t * 10))
    return Frame(
        time=t,
        position=rng.normal(size=(n, 2)),
        velocity=rng.normal(size=(n, 2)),
        pressure=rng.normal(size=n),
        kind=np.array([0, 0, 1, 2, 2], dtype=np.int8)[:n],
        free_surface=np.array([True, False, False, False, False])[:n],
    )


def test_frames_and_summary_round_trip(tmp_path):
    w = RunWriter(tmp_path, 'scene = "still-water"\n')
    frames = [_frame(0.0), _frame(0.1)]
    for i, fr in enumerate(frames):
        w.write_frame(i, fr)
    w.write_summary({"status": "ok", "steps": 3})
    with h5py.File(tmp_path / "particles.h5", "r") as f:
        assert f.attrs["scene"] == 'scene = "still-water"\n'
        g = f["frames/000001"]
        assert g.attrs["time"] == pytest.approx(0.1)
        assert g["position"].shape == (5, 2) and g["kind"].dtype == np.int8 and g["free_surface"].dtype == np.uint8
    run = read_run(tmp_path)
    assert len(run) == 2 and run.summary["steps"] == 3
    assert run.frame(0)["free_surface"].dtype == bool
    np.testing.assert_array_equal(run.frame(0)["free_surface"], frames[0].free_surface)
    np.testing.assert_array_equal(run.frame(1)["pressure"], frames[1].pressure)
    # Links are resolved relative to the file, not the working directory.
    cwd = os.getcwd()
    try:
        os.chdir("/")
        np.testing.assert_array_equal(read_run(tmp_path).frame(0)["velocity"], frames[0].velocity)
    finally:
        os.chdir(cwd)


def test_xdmf_describes_every_frame_over_the_hdf5_datasets(tmp_path):
    """particles.xdmf parses; each grid's time is its frame's, and every dataset it names exists with its shape and type."""
    import xml.etree.ElementTree as ET

    w = RunWriter(tmp_path, 'scene = "still-water"\n')
    frames = [_frame(0.0), _frame(0.1), _frame(0.25)]
    for i, fr in enumerate(frames):
        w.write_frame(i, fr)
    root = ET.parse(tmp_path / "particles.xdmf").getroot()
    collection = root.find("Domain/Grid")
    assert collection.get("CollectionType") == "Temporal"
    grids = collection.findall("Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == [fr.time for fr in frames]
    types = {("Float", 8): np.float64, ("Char", 1): np.int8, ("UChar", 1): np.uint8}
    for grid, frame in zip(grids, frames, strict=True):
        topology = grid.find("Topology")
        assert topology.get("TopologyType") == "Polyvertex" and int(topology.get("NumberOfElements")) == 5
        assert grid.find("Geometry").get("GeometryType") == "XY"
        items = {"position": grid.find("Geometry/DataItem")}
        items |= {a.get("Name"): a.find("DataItem") for a in grid.findall("Attribute")}
        assert set(items) == {"position", "velocity", "pressure", "kind", "free_surface"}
        for key, item in items.items():
            file, path = item.text.split(":")
            with h5py.File(tmp_path / file, "r") as f:
                data = f[path][...]
            assert tuple(int(d) for d in item.get("Dimensions").split()) == data.shape
            assert types[(item.get("NumberType"), int(item.get("Precision")))] == data.dtype
            np.testing.assert_array_equal(data, np.asarray(getattr(frame, key)).astype(data.dtype))


def test_xdmf_opens_in_vtk_as_a_time_series(tmp_path):
    """VTK's XDMF reader (ParaView's "Xdmf Reader") reads every frame with its fields.

    Needs the ``vtk`` wheel (the ``dev`` extra), which is too large for the test extra.
    """
    pytest.importorskip("vtkmodules.vtkIOXdmf2")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as Pipeline
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    w = RunWriter(tmp_path, 'scene = "still-water"\n')
    frames = [_frame(0.0)._replace(porosity=np.linspace(0.5, 1.0, 5)), _frame(0.1), _frame(0.25)]
    frames[1] = frames[1]._replace(porosity=np.full(5, 0.7))
    frames[2] = frames[2]._replace(porosity=np.full(5, 0.9))
    for i, fr in enumerate(frames):
        w.write_frame(i, fr)
    reader = vtkXdmfReader()
    reader.SetFileName(str(tmp_path / "particles.xdmf"))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(Pipeline.TIME_STEPS())
    np.testing.assert_allclose(times, [f.time for f in frames])
    for fr in frames:
        reader.UpdateTimeStep(fr.time)
        grid = reader.GetOutputDataObject(0)
        assert grid.GetNumberOfPoints() == grid.GetNumberOfCells() == 5  # one vertex cell per particle
        points = vtk_to_numpy(grid.GetPoints().GetData())
        np.testing.assert_array_equal(points[:, :2], fr.position)
        data = grid.GetPointData()
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("pressure")), fr.pressure)
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("velocity"))[:, :2], fr.velocity)
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("kind")), fr.kind)
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("free_surface")), fr.free_surface)
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("porosity")), fr.porosity)


def test_porosity_field_round_trips_and_enters_the_xdmf(tmp_path):
    import xml.etree.ElementTree as ET

    w = RunWriter(tmp_path, 'scene = "porous-still-water"\n')
    frame = _frame(0.0)._replace(porosity=np.array([1.0, 0.49, 0.7, 1.0, 1.0]))
    w.write_frame(0, frame)
    np.testing.assert_array_equal(read_run(tmp_path).frame(0)["porosity"], frame.porosity)
    grid = ET.parse(tmp_path / "particles.xdmf").getroot().find("Domain/Grid/Grid")
    item = next(a for a in grid.findall("Attribute") if a.get("Name") == "porosity").find("DataItem")
    assert item.text == "frames/000000.h5:/porosity" and item.get("Dimensions") == "5"


def test_interrupted_write_leaves_previous_file_intact(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text(json.dumps({"status": "ok"}))
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("{ half a fi")
            raise RuntimeError("interrupted")
    assert json.loads(target.read_text()) == {"status": "ok"}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_written_files_have_the_usual_mode(tmp_path):
    """Atomic writes go through a private temporary file; the result must still get the umask's mode."""
    mask = os.umask(0o022)
    os.umask(mask)
    with atomic_path(tmp_path / "a.txt") as tmp:
        tmp.write_text("x")
    plain = tmp_path / "b.txt"
    plain.write_text("x")
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == plain.stat().st_mode & 0o777
