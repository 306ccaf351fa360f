"""The reproduction as one HTML page (``index.html`` of ``acrobot-mj reproduce``) that opens from disk in any browser.

The figures and the video are embedded (base64 data URIs), so the page alone shows everything wherever it is
copied; a video larger than :data:`EMBED_VIDEO_MAX` is the MP4 beside the page instead, by relative path (which is
also the ``<video>``'s second source). No script, no style sheet or font from elsewhere: nothing is fetched.
"""

from __future__ import annotations

import base64
import html
import platform
from datetime import datetime, timezone
from pathlib import Path

from acrobot_mj.files import atomic_write
from acrobot_mj import __version__

__all__ = ["versions", "reproduction_page", "write_page"]

#: MIME types of the images a page embeds, by suffix
_IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}

#: largest MP4 embedded in the page [bytes]; a larger one is only referred to by its name
EMBED_VIDEO_MAX = 32 * 2**20

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2rem auto; max-width: 72rem;
       padding: 0 1rem; color: #1b1b1b; line-height: 1.45; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; } h2 { font-size: 1.2rem; margin-top: 2rem; }
p.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; width: 100%; font-size: 0.92rem; }
th, td { border: 1px solid #ccc; padding: 0.35rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.holds-yes { color: #1a7f37; } td.holds-no { color: #b42318; font-weight: 600; }
figure { margin: 1rem 0; } figure img, video { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9rem; }
.grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(30rem, 1fr)); gap: 1rem; }
code { background: #f4f4f4; padding: 0.1rem 0.3rem; }
"""


def versions() -> dict[str, str]:
    """The versions a result depends on: acrobot-mj, MuJoCo, numpy, python-control, Python and the platform."""
    import control
    import mujoco
    import numpy

    return {"acrobot-mj": __version__, "MuJoCo": mujoco.__version__, "numpy": numpy.__version__,
            "python-control": control.__version__, "Python": platform.python_version(),
            "platform": platform.platform()}


def _image(path: Path, alt: str, caption: str) -> str:
    path = Path(path)
    kind = _IMAGE_TYPES.get(path.suffix.lower())
    if kind is None:  # e.g. a PDF figure: a link, which any browser opens
        body = f'<a href="{html.escape(path.name)}">{html.escape(path.name)}</a>'
    else:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        body = f'<img src="data:{kind};base64,{data}" alt="{html.escape(alt)}">'
    return f"<figure>{body}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _claims_table(claims) -> str:
    """The claims (:class:`~acrobot_mj.studies.reproduce.Claim`) as an HTML table, one row each."""
    verdict = {True: ("yes", "holds-yes"), False: ("no", "holds-no"), None: ("n/a", "holds-na")}
    rows = []
    for c in claims:
        text, css = verdict[c.holds]
        rows.append(f'<tr data-key="{html.escape(c.key)}"><td>{html.escape(c.claim)}</td><td>{html.escape(c.where)}'
                    f"</td><td>{html.escape(c.paper)}</td><td>{html.escape(c.measured)}</td>"
                    f'<td class="{css}">{text}</td></tr>')
    return ('<table id="claims"><thead><tr><th>claim</th><th>where</th><th>paper</th><th>measured (acrobot-mj)</th>'
            "<th>holds</th></tr></thead><tbody>\n" + "\n".join(rows) + "\n</tbody></table>")


def reproduction_page(claims, figures: dict[str, tuple[Path, str]], *, video: Path | None = None,
                      poster: Path | None = None, summary: str = "", command: str = "",
                      version_info: dict[str, str] | None = None) -> str:
    """The page's HTML text.

    Args:
      claims: the claims, in table order.
      figures: caption -> (image file, alt text); PNG, SVG or JPEG are embedded, any other file is linked.
      video: the MP4, embedded up to :data:`EMBED_VIDEO_MAX` and referred to by its name (a source for when it
        sits beside the page); None: no video section.
      poster: an image embedded as the video's poster (the frame shown before it plays).
      summary: one sentence above the table.
      command: the command line that made the page.
      version_info: :func:`versions` (default: those of this process).
    """
    version_info = versions() if version_info is None else version_info
    held = sum(c.holds is True for c in claims)
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             "<title>acrobot-mj: reproduction of the vertical Acrobot paper</title>",
             f"<style>{_STYLE}</style></head><body>",
             "<h1>Reproduction: A Simple Control Strategy Based on Trajectory Planning for Vertical Acrobot</h1>",
             f'<p class="sub">acrobot-mj {html.escape(version_info.get("acrobot-mj", ""))}, MuJoCo'
             f' {html.escape(version_info.get("MuJoCo", ""))}; {held} of {len(claims)} claims hold.'
             f" {html.escape(summary)}</p>"]
    if video is not None:
        poster_attr = ""
        if poster is not None:
            poster_attr = f' poster="data:image/png;base64,{base64.b64encode(Path(poster).read_bytes()).decode()}"'
        name = html.escape(Path(video).name)
        embedded = ""
        if Path(video).stat().st_size <= EMBED_VIDEO_MAX:
            embedded = (f'<source src="data:video/mp4;base64,{base64.b64encode(Path(video).read_bytes()).decode()}"'
                        ' type="video/mp4">')
        parts += ["<h2>The swing-up with (26)</h2>",
                  f'<video id="swingup" controls preload="metadata" width="960"{poster_attr}>{embedded}'
                  f'<source src="{name}" type="video/mp4">'
                  f'Your browser cannot play this video: open <a href="{name}">{name}</a>.</video>',
                  f'<p class="sub">The video is also the file <a href="{name}">{name}</a> beside this page.</p>']
    parts += ["<h2>The paper's claims</h2>", _claims_table(claims), "<h2>Figures</h2>", '<div class="grid">']
    parts += [_image(path, alt, caption) for caption, (path, alt) in figures.items()]
    parts += ["</div>", "<h2>Made by</h2>", f"<p><code>{html.escape(command)}</code> on"
              f" {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}</p>",
              '<table id="versions"><tbody>']
    parts += [f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in version_info.items()]
    parts += ["</tbody></table>", "</body></html>", ""]
    return "\n".join(parts)


def write_page(path, text: str) -> Path:
    """Write the page atomically (never a partial file under ``path``); returns ``path``."""
    return atomic_write(Path(path), lambda tmp: tmp.write_text(text, encoding="utf-8"))
