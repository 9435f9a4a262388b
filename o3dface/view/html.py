"""`o3dface view TAKE --html OUT.html`: the viewer as one file that opens from disk.

    size, dropped = write_html("takes/t1", "t1.html", max_mb=50)

The file holds the page, three.js, the take's description and every character's .glb
(base64, a third larger than the .glb). No network at all when it is opened (its
Content-Security-Policy allows none). Past `max_mb` the characters are slimmed
(o3dface.view.slim) in steps until the file fits: first the morph targets' normals, then
half, a quarter, ... of the morph targets (frames or principal components); `dropped` says
what went, and the command prints it as a warning. A take that does not fit even then is
written anyway at its smallest, with a warning.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from .server import STATIC, page_html
from .take import TakeError, describe_take

__all__ = ["write_html", "DEFAULT_MAX_MB"]

DEFAULT_MAX_MB = 50.0
FILE_CSP = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src blob: data:; "
            "connect-src blob: data:; base-uri 'none'; form-action 'none'")
# (normals kept, share of morph targets kept), tried in order until the file fits
_STEPS = [(True, 1.0), (False, 1.0), (False, 0.5), (False, 0.25), (False, 0.125), (False, 0.0625)]


def _script(text):
    return text.replace("</script", "<\\/script").replace("<!--", "<\\!--")


def _page(info, glbs):
    css = (STATIC / "view.css").read_text(encoding="utf-8")
    head = (f'<meta http-equiv="Content-Security-Policy" content="{html.escape(FILE_CSP)}">\n'
            f"<style>{css}</style>\n"
            f'<script type="application/json" id="o3d-take">{_script(json.dumps(info, separators=(",", ":")))}</script>\n')
    for rel, data in glbs.items():
        head += (f'<script type="text/plain" data-glb="{html.escape(rel)}">'
                 f"{base64.b64encode(data).decode('ascii')}</script>\n")
    licence = html.escape((STATIC / "LICENSE-three.txt").read_text(encoding="utf-8"))
    head += f'<script type="text/plain" id="three-licence">{licence}</script>\n'
    head += f"<script>{_script((STATIC / 'three.min.js').read_text(encoding='utf-8'))}</script>\n"
    head += f"<script>{_script((STATIC / 'view.js').read_text(encoding='utf-8'))}</script>"
    return page_html(head).encode("utf-8")


def write_html(take_dir, out, max_mb=DEFAULT_MAX_MB):
    """Write the single-file viewer of `take_dir` to `out` atomically; returns (bytes, [dropped])."""
    from .. import atomic
    from .slim import slim_glb

    info = describe_take(take_dir)
    if not info["complete"]:
        raise TakeError(f"{take_dir}: the take is still being written; serve it (o3dface view) or wait for it")
    root = Path(take_dir)
    rels = ([info["source"]["glb"]] if info["source"] else []) + [t["glb"] for t in info["targets"]]
    raw = {}
    for rel in rels:
        try:
            raw[rel] = (root / rel).read_bytes()
        except OSError as exc:
            raise TakeError(f"{root / rel}: {exc.strerror or exc}") from None
    cap = max_mb * 1e6
    dropped, full = [], None
    for normals, keep in _STEPS:
        glbs, what = {}, []
        for rel, data in raw.items():
            if normals and keep == 1.0:
                glbs[rel] = data
                continue
            try:
                glbs[rel], w = slim_glb(data, normals=normals, keep=keep)
            except (ValueError, KeyError, IndexError, TypeError) as exc:
                glbs[rel], w = data, [f"could not be made smaller ({exc})"]
            what += [f"{rel}: {x}" for x in w]
        page = _page(info, glbs)
        full = full or len(page)
        dropped = ([f"the whole take would be {full / 1e6:.1f} MB, over --max-mb {max_mb:g}; dropped to fit:"]
                   + what if what else [])
        if len(page) <= cap:
            break
    else:
        dropped.append(f"the file is {len(page) / 1e6:.1f} MB, over --max-mb {max_mb:g} even so")
    atomic.write_bytes(out, page)
    return len(page), dropped
