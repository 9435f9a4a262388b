"""The Open3D GUI (`o3dface app`): views and panels over plain controller classes.

Imported only when the app starts (open3d.visualization.gui is heavy); `apps/o3dface_app.py`
is a launcher for it.
"""
