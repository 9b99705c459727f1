"""The daemon's frame sources: a real camera through OpenCV (V4L2, file, RTSP, GStreamer), and
for vehicles with none, such as SITL, a scene rendered at the pose the autopilot reports. It may
import the foundations; only `scene_source.py`, the emulator's by nature, may import
`emulation/`, so a real camera never loads the emulator."""
