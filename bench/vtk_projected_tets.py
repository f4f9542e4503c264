#!/usr/bin/python3
"""Times VTK's volume mappers for unstructured grids on a shell that `meso shell` wrote.

The peer of meso's semi-transparent renderer in issue 13's comparison: the same tets, the same view
and image size, drawn by VTK 9's projected-tetrahedra mapper (a visibility sort of the cells on the
CPU each frame, then the tets splatted through OpenGL: here Mesa llvmpipe) and, for reference, its
unstructured-grid ray caster. The scalar is the shell height w (the third component of the file's
point data `uvw`) through a grey ramp with an opacity ramp: no texture, no lighting, so the peer does
less than meso does per pixel.

Each timed frame nudges the camera by a hair (alternately +-1e-3 degrees of azimuth) so that the
mapper re-sorts, as meso sorts every frame. Prints one line per mapper: median, min and max frame
time in ms over --frames frames after one warm-up frame, and the covered pixels of the last frame.

Run under an X server (xvfb-run -a); bench/vtk_compare.sh does the set-up.
"""
import argparse
import statistics
import sys
import time


def parse_vec(text):
    v = [float(x) for x in text.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: want x,y,z")
    return v


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("vtu", help="shell written by `meso shell -o FILE.vtu`")
    ap.add_argument("--eye", type=parse_vec, required=True)
    ap.add_argument("--target", type=parse_vec, required=True)
    ap.add_argument("--up", type=parse_vec, default=[0.0, 1.0, 0.0])
    ap.add_argument("--fov", type=float, default=40.0, help="vertical field of view, degrees")
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=512)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--mappers", default="projected,raycast", help="comma-separated: projected, raycast")
    ap.add_argument("--png", help="write the last projected-tetrahedra frame here")
    args = ap.parse_args()

    try:
        import vtk
    except ImportError:
        sys.exit("vtk_projected_tets.py: no module vtk (apt-get install python3-vtk9)")

    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(args.vtu)
    reader.Update()
    grid = reader.GetOutput()
    if grid.GetNumberOfCells() == 0:
        sys.exit(f"{args.vtu}: no cells (not a shell from `meso shell`?)")
    uvw = grid.GetPointData().GetArray("uvw")
    if uvw is None:
        sys.exit(f"{args.vtu}: no point array uvw")
    w = vtk.vtkFloatArray()
    w.SetName("w")
    w.SetNumberOfTuples(uvw.GetNumberOfTuples())
    for i in range(uvw.GetNumberOfTuples()):
        w.SetValue(i, uvw.GetComponent(i, 2))
    grid.GetPointData().AddArray(w)
    grid.GetPointData().SetActiveScalars("w")
    # The projected-tetrahedra mapper wants tets with doubles-free float points; the shell is already.

    colour = vtk.vtkColorTransferFunction()
    colour.AddRGBPoint(0.0, 0.35, 0.25, 0.15)
    colour.AddRGBPoint(1.0, 0.9, 0.85, 0.7)
    opacity = vtk.vtkPiecewiseFunction()
    opacity.AddPoint(0.0, 0.9)
    opacity.AddPoint(1.0, 0.05)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(colour)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(0.01)
    prop.ShadeOff()
    prop.SetInterpolationTypeToLinear()

    ren = vtk.vtkRenderer()
    ren.SetBackground(0.0, 0.0, 0.0)
    win = vtk.vtkRenderWindow()
    win.SetSize(args.width, args.height)
    win.AddRenderer(ren)
    win.SetMultiSamples(0)
    cam = ren.GetActiveCamera()

    def frame_camera():
        cam.SetPosition(*args.eye)
        cam.SetFocalPoint(*args.target)
        cam.SetViewUp(*args.up)
        cam.SetViewAngle(args.fov)
        ren.ResetCameraClippingRange()

    for name in [m.strip() for m in args.mappers.split(",") if m.strip()]:
        if name == "projected":
            mapper = vtk.vtkProjectedTetrahedraMapper()
        elif name == "raycast":
            mapper = vtk.vtkUnstructuredGridVolumeRayCastMapper()
        else:
            sys.exit(f"--mappers: unknown mapper {name!r} (projected, raycast)")
        mapper.SetInputData(grid)
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        ren.RemoveAllViewProps()
        ren.AddVolume(volume)
        frame_camera()
        win.Render()  # warm-up: uploads, first sort
        if name == "projected" and not mapper.IsSupported(win):
            sys.exit("vtkProjectedTetrahedraMapper: not supported by this OpenGL")
        times = []
        for k in range(args.frames):
            frame_camera()
            cam.Azimuth(1e-3 if k % 2 == 0 else -1e-3)
            t0 = time.perf_counter()
            win.Render()
            times.append((time.perf_counter() - t0) * 1e3)
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(win)
        grab.ReadFrontBufferOff()
        grab.Update()
        img = grab.GetOutput()
        scalars = img.GetPointData().GetScalars()
        covered = sum(
            1 for i in range(scalars.GetNumberOfTuples()) if any(scalars.GetComponent(i, c) > 0 for c in range(3)))
        print(f"vtk {name}: {statistics.median(times):.1f} ms median, {min(times):.1f}-{max(times):.1f} ms, "
              f"{args.frames} frames, {grid.GetNumberOfCells()} tets, {args.width}x{args.height}, "
              f"{covered} covered pixels")
        if args.png and name == "projected":
            png = vtk.vtkPNGWriter()
            png.SetFileName(args.png)
            png.SetInputConnection(grab.GetOutputPort())
            png.Write()


if __name__ == "__main__":
    main()
