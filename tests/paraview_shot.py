"""Run by pvbatch (not by pytest): open a modes XDMF as ParaView users do, step the time to
a mode's frequency, warp by the mode and save a screenshot.

Usage: pvbatch paraview_shot.py MODES.xdmf FREQUENCY_HZ SCREENSHOT.png [ARRAY]
Prints the time values and the range of |ARRAY| at that time, for the test to check.
ARRAY (default mode_shape) is the point vector to warp by, e.g. displacement_m for the
ParaView files of a run, whose time values are seconds.
"""
import sys

from paraview.simple import (GetActiveViewOrCreate, ResetCamera, SaveScreenshot, Show,
                             WarpByVector, Xdmf3ReaderT)

path, frequency, png = sys.argv[1], float(sys.argv[2]), sys.argv[3]
array = sys.argv[4] if len(sys.argv) > 4 else "mode_shape"
reader = Xdmf3ReaderT(FileName=[path])
reader.UpdatePipelineInformation()
print("times", " ".join(repr(t) for t in reader.TimestepValues))
warp = WarpByVector(Input=reader)
warp.Vectors = ["POINTS", array]
warp.UpdatePipeline(frequency)
low, high = warp.PointData[array].GetRange(-1)
print("magnitude_range", low, high)
# Scale the mode so that its largest displacement is a tenth of the model's size.
b = reader.GetDataInformation().GetBounds()
size = max(b[1] - b[0], b[3] - b[2], b[5] - b[4])
warp.ScaleFactor = 0.1 * size / high if high > 0 else 1.0
view = GetActiveViewOrCreate("RenderView")
view.ViewTime = frequency
display = Show(warp, view)
display.ColorArrayName = ["POINTS", array]
view.CameraPosition = [0.6 * size, -1.5 * size, 0.8 * size]
view.CameraViewUp = [0, 0, 1]
ResetCamera(view)
SaveScreenshot(png, view, ImageResolution=[640, 480])
