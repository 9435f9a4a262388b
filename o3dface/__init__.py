"""o3dface: retarget a performer's facial expression onto any face mesh, every frame.

`import o3dface` is light: numpy only. The deformers, the tracker (OpenCV DNN), the
capture readers (Open3D sensors) and the GUI are imported where they are used.
"""

__version__ = "0.1.0"
