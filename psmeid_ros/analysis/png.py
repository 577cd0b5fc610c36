"""One writer for every PNG the project makes: readable size, resolution and a title.

Every figure is written at :data:`MIN_DPI` or more, with the resolution raised until the
image is at least :data:`MIN_WIDTH_PX` wide, and carries its title (the figure's
``suptitle``, else its axes' titles joined by `` | ``) in the PNG ``Title`` text chunk, so a
test or a viewer reads it from the file. A figure without any title is refused.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["MIN_DPI", "MIN_WIDTH_PX", "figure_title", "save_png"]

#: Lowest resolution of a written PNG, dots per inch.
MIN_DPI = 120
#: Narrowest written PNG, pixels.
MIN_WIDTH_PX = 900
#: Legend and annotation text size, points (12 px and more at MIN_DPI).
SMALL_FONT = 8


def figure_title(fig: Figure) -> str:
    """The figure's title: its ``suptitle``, else its axes' non-empty titles."""
    sup = fig.get_suptitle()
    if sup:
        return sup
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    return " | ".join(titles)


def save_png(fig: Figure, path: str | Path, *, palette: int | None = None) -> Path:
    """Write ``fig`` to ``path`` (PNG) and close it.

    Args:
        fig: the figure (with a title: see :func:`figure_title`).
        path: the PNG file.
        palette: store with an adaptive palette of this many colours (smaller files for
            line plots); None = 24-bit RGB(A) as matplotlib writes it.

    Raises:
        ValueError: the figure has no title.
    """
    import matplotlib.pyplot as plt
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    title = figure_title(fig)
    if not title:
        plt.close(fig)
        raise ValueError(f"figure for {path} has no title")
    width_in = float(fig.get_size_inches()[0])
    dpi = max(MIN_DPI, math.ceil(MIN_WIDTH_PX / width_in))
    out = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    plt.close(fig)
    buf.seek(0)
    info = PngInfo()
    info.add_text("Title", title)
    with Image.open(buf) as im:
        img = im.convert("RGB")
        if palette is not None:
            img = img.quantize(colors=palette)
        img.save(out, format="PNG", optimize=True, dpi=(dpi, dpi), pnginfo=info)
    return out
