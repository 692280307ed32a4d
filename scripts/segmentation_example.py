#!/usr/bin/env python3
"""A stomach as a segmentation gives it, for trying the mesh import (docs/geometry.md).

The built-in stomach's surface (a VTP written by `gastrosim surface`, in mm) is closed, turned
into a voxel mask at SPACING mm, and brought back as 3D Slicer would export a segmentation:
a marching-cubes surface (VTK's flying edges) with windowed-sinc smoothing, cut open by two
planes 3 mm inside the cardia and pylorus rings, the largest piece kept, triangulated and
written as binary STL (mm).

    gastrosim surface --scenario inflation --set grid.around=128 --set grid.along=129 --out stomach.vtp
    python3 scripts/segmentation_example.py stomach.vtp segmented.stl --spacing 1.5
    gastrosim check --scenario inflation-mesh --set 'geometry.file="segmented.stl"'

Needs the `vtk` Python package (pip install vtk).
"""

import argparse

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy


def segment(surface, out, spacing, around, along):
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(surface)
    r.Update()
    pd = r.GetOutput()
    pts = vtk_to_numpy(pd.GetPoints().GetData()).reshape(along, around, 3)
    # The planes of the two end rings, their normals pointing into the tube.
    ends = []
    for j, inward in [(0, 1), (along - 1, -1)]:
        ring = pts[j]
        c = ring.mean(0)
        n = np.linalg.svd(ring - c)[2][2]
        if np.dot(pts[j + inward].mean(0) - c, n) < 0:
            n = -n
        ends.append((c, n))
    fill = vtk.vtkFillHolesFilter()
    fill.SetInputData(pd)
    fill.SetHoleSize(1e6)
    normals = vtk.vtkPolyDataNormals()
    normals.SetInputConnection(fill.GetOutputPort())
    normals.ConsistencyOn()
    normals.AutoOrientNormalsOn()
    normals.Update()
    closed = normals.GetOutput()
    b = closed.GetBounds()
    origin = [b[0] - 3 * spacing, b[2] - 3 * spacing, b[4] - 3 * spacing]
    dims = [int((b[2 * k + 1] - b[2 * k]) / spacing) + 7 for k in range(3)]
    img = vtk.vtkImageData()
    img.SetSpacing(spacing, spacing, spacing)
    img.SetOrigin(origin)
    img.SetDimensions(dims)
    img.AllocateScalars(vtk.VTK_UNSIGNED_CHAR, 1)
    img.GetPointData().GetScalars().Fill(1)
    stencil = vtk.vtkPolyDataToImageStencil()
    stencil.SetInputData(closed)
    stencil.SetOutputOrigin(origin)
    stencil.SetOutputSpacing([spacing] * 3)
    stencil.SetOutputWholeExtent(img.GetExtent())
    mask = vtk.vtkImageStencil()
    mask.SetInputData(img)
    mask.SetStencilConnection(stencil.GetOutputPort())
    mask.ReverseStencilOff()
    mask.SetBackgroundValue(0)
    cubes = vtk.vtkFlyingEdges3D()
    cubes.SetInputConnection(mask.GetOutputPort())
    cubes.SetValue(0, 0.5)
    smooth = vtk.vtkWindowedSincPolyDataFilter()
    smooth.SetInputConnection(cubes.GetOutputPort())
    smooth.SetNumberOfIterations(20)
    smooth.SetPassBand(0.05)
    smooth.NormalizeCoordinatesOn()
    smooth.Update()
    s = smooth.GetOutput()
    for c, n in ends:
        plane = vtk.vtkPlane()
        plane.SetOrigin(*(c + 3.0 * n))
        plane.SetNormal(*n)
        clip = vtk.vtkClipPolyData()
        clip.SetInputData(s)
        clip.SetClipFunction(plane)
        clip.Update()
        s = clip.GetOutput()
    largest = vtk.vtkPolyDataConnectivityFilter()
    largest.SetInputData(s)
    largest.SetExtractionModeToLargestRegion()
    clean = vtk.vtkCleanPolyData()
    clean.SetInputConnection(largest.GetOutputPort())
    tri = vtk.vtkTriangleFilter()
    tri.SetInputConnection(clean.GetOutputPort())
    tri.Update()
    w = vtk.vtkSTLWriter()
    w.SetFileName(out)
    w.SetInputData(tri.GetOutput())
    w.SetFileTypeToBinary()
    w.Write()
    return tri.GetOutput().GetNumberOfPoints(), tri.GetOutput().GetNumberOfCells()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("surface", help="the VTP of `gastrosim surface` (mm)")
    ap.add_argument("out", help="the STL to write")
    ap.add_argument("--spacing", type=float, default=1.5, help="voxel size (mm)")
    ap.add_argument("--around", type=int, default=128, help="the VTP's grid around")
    ap.add_argument("--along", type=int, default=129, help="the VTP's grid along")
    a = ap.parse_args()
    v, t = segment(a.surface, a.out, a.spacing, a.around, a.along)
    print(f"wrote {a.out}: {v} vertices, {t} triangles (voxels of {a.spacing} mm)")


if __name__ == "__main__":
    main()
