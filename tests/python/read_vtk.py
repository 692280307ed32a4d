#!/usr/bin/env python3
"""Read gastrosim VTK output back with the real VTK library and print JSON.

Usage:
    python3 read_vtk.py FILE.vts
        -> {"dims": [nx, ny, nz], "points": [[x, y, z], ...],
            "arrays": {"name": [...], ...}, "time": value or null}
           Scalar/Int arrays are flat lists, vector arrays lists of 3.
           "time" is the FieldData array TimeValue (first value) or null.
    python3 read_vtk.py FILE.pvd
        -> {"frames": [{"time": t, "file": f, "dims": [...], "n_arrays": k}, ...]}
           "file" is the path as written in the .pvd (relative to its
           directory); each referenced .vts is read with VTK.

Exactly one JSON object is printed to stdout. Floats are printed with
Python's repr (round-trip exact for Float64). Non-finite values appear as
NaN/Infinity (Python json's default, not strict JSON).

Exit status 1 with a message on stderr if vtk/numpy are missing or a file
cannot be read.
"""

import json
import os
import sys
import xml.etree.ElementTree as ET


def die(msg):
    print(f"read_vtk.py: {msg}", file=sys.stderr)
    sys.exit(1)


try:
    import vtk
    from vtk.util import numpy_support
except ImportError as e:  # vtk or numpy missing
    die(f"cannot import vtk / vtk.util.numpy_support ({e}); install with `pip install vtk numpy`")


class _ErrorCatcher:
    """Collects VTK error events so a bad file is a failure, not a warning."""

    def __init__(self):
        self.errors = []

    def __call__(self, obj, event):
        self.errors.append(event)


def _to_list(arr):
    """vtkDataArray -> nested Python list (tuples of >1 component as lists)."""
    a = numpy_support.vtk_to_numpy(arr)
    return a.tolist()


def read_vts(path):
    if not os.path.isfile(path):
        die(f"no such file: {path}")
    # Route VTK's error messages to stderr instead of a popup/stdout.
    out_win = vtk.vtkOutputWindow.GetInstance()
    if hasattr(out_win, "SetDisplayModeToAlwaysStdErr"):
        out_win.SetDisplayModeToAlwaysStdErr()
    reader = vtk.vtkXMLStructuredGridReader()
    catcher = _ErrorCatcher()
    reader.AddObserver("ErrorEvent", catcher)
    reader.SetFileName(path)
    reader.Update()
    grid = reader.GetOutput()
    if catcher.errors or reader.GetErrorCode() != 0 or grid is None or grid.GetNumberOfPoints() == 0:
        die(f"VTK could not read {path}")

    try:  # VTK >= 9.x python wrapping wants an output argument
        dims = [0, 0, 0]
        grid.GetDimensions(dims)
    except TypeError:
        dims = list(grid.GetDimensions())
    dims = [int(d) for d in dims]
    points = _to_list(grid.GetPoints().GetData())
    pd = grid.GetPointData()
    arrays = {}
    for idx in range(pd.GetNumberOfArrays()):
        arr = pd.GetAbstractArray(idx)
        name = arr.GetName()
        if isinstance(arr, vtk.vtkDataArray):
            arrays[name] = _to_list(arr)
        else:
            arrays[name] = [arr.GetVariantValue(t).ToString() for t in range(arr.GetNumberOfValues())]
    time = None
    fd = grid.GetFieldData()
    if fd is not None:
        t = fd.GetArray("TimeValue")
        if t is not None and t.GetNumberOfTuples() > 0:
            time = float(t.GetTuple1(0))
    return {"dims": dims, "points": points, "arrays": arrays, "time": time}


def read_pvd(path):
    if not os.path.isfile(path):
        die(f"no such file: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        die(f"cannot parse {path}: {e}")
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        die(f"{path} is not a VTK Collection file")
    base = os.path.dirname(os.path.abspath(path))
    frames = []
    for ds in root.iter("DataSet"):
        rel = ds.get("file")
        if rel is None:
            die(f"{path}: DataSet without file attribute")
        ts = ds.get("timestep")
        time = float(ts) if ts is not None else None
        info = read_vts(os.path.join(base, rel))
        frames.append(
            {"time": time, "file": rel, "dims": info["dims"], "n_arrays": len(info["arrays"])}
        )
    return {"frames": frames}


def main(argv):
    if len(argv) != 2:
        die("usage: read_vtk.py FILE.vts | FILE.pvd")
    path = argv[1]
    ext = os.path.splitext(path)[1].lower()
    if ext == ".vts":
        result = read_vts(path)
    elif ext == ".pvd":
        result = read_pvd(path)
    else:
        die(f"unsupported extension {ext!r} (expected .vts or .pvd)")
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
