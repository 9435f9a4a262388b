"""Launcher for the o3dface GUI: `python apps/o3dface_app.py [options]` is `o3dface app [options]`.

The GUI itself is the package o3dface.app (installed with o3dface, imported only when the app
starts, so `import o3dface` stays light); this folder holds launchers, not an importable
package (a top-level `apps` package would clash with any other project's `apps`).
"""

import sys

if __name__ == "__main__":
    from o3dface.app.retarget_app import main

    sys.exit(main(sys.argv[1:]))
