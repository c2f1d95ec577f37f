"""Constants more than one layer uses (docs/design.md §1 says where each comes from)."""

from __future__ import annotations

import numpy as np

#: What a batch input is: a file whose extension (compared in lower case) is one of these,
#: whether it is named directly or found in a folder (one rule, issue 22). They are the
#: extensions of the image formats OpenImageIO reads (its ``extension_list``), as a fixed
#: list so that discovery is the same on every machine whatever plugins its build has (a
#: listed file it cannot read fails, naming the file), less what is not a source texture:
#: maketx's outputs (``.tx``, ``.env``, ``.sm``, ``.vsm``) and the generic ``.z``,
#: ``.int``, ``.bw``, ``.pic``, ``.null``, ``.term``, ``.zfile``.
IMAGE_EXTENSIONS = (
    ".png", ".jpg", ".jpeg", ".jpe", ".jif", ".jfif", ".jfi", ".tif", ".tiff", ".exr", ".sxr", ".mxr",
    ".hdr", ".rgbe", ".tga", ".tpic", ".bmp", ".dib", ".gif", ".psd", ".pdd", ".psb", ".dpx", ".cin",
    ".pnm", ".ppm", ".pgm", ".pbm", ".pfm", ".webp", ".jp2", ".j2k", ".j2c", ".jph", ".jxl", ".sgi",
    ".rgb", ".rgba", ".iff", ".dds", ".ico", ".fits", ".rla", ".heic", ".heif", ".avif",
)

#: How the stored values of an image are read: ``auto`` = 8/16-bit integer files are
#: sRGB-encoded, float files linear.
COLORSPACES = ("auto", "srgb", "linear")

#: Rec. 709 luminance weights of linear R, G, B: how strongly each channel changes
#: perceived brightness (used to rank colour frequencies and to grey a colour radiance).
LUMA = np.array([0.2126, 0.7152, 0.0722])
LUMA.setflags(write=False)

#: Arithmetic of the sampling kernels: name -> numpy dtype.
PRECISIONS = {"float64": np.float64, "float32": np.float32}

#: The bundle format (``<stem>.ftex/manifest.json`` ``format`` and ``format_version``).
#: Version 2 added the ``integrity`` records (size and SHA-256 of every file); version 3
#: the split pyramid (``mip_residual.exr``, issue 21), which a reader of version 2 would
#: read without its residual: only bundles that have one are written as version 3, every
#: other as version 2. Version-1 and -2 bundles still load.
BUNDLE_FORMAT = "fourtex-bundle"
BUNDLE_FORMAT_VERSION = 3
#: The format version of a bundle without a residual file (every ``--storage float`` one).
PLAIN_BUNDLE_FORMAT_VERSION = 2

#: EXR compressions offered for bundles. Float32 texels of real textures compress
#: poorly: zip level 1 saves about 20% of the bytes for about 3x the write time of
#: ``none`` (measured on 1024x1024 RGB: 0.22 s / 13.1 MB versus 0.07 s / 16.4 MB).
#: ``auto`` (the default) chooses per part by what it stores (fourtex.formats.storage):
#: zip level 1, or pxr24 for the sets' float32 values rounded to 16 significant bits, which
#: pxr24 stores exactly in 3 bytes (docs/choices.md, "Issue 21: pre-processing at maketx's pace").
BUNDLE_COMPRESSIONS = ("auto", "zip:1", "zip", "none", "rle", "piz")
DEFAULT_BUNDLE_COMPRESSION = "auto"
#: How a bundle stores its numbers (``--storage``): ``auto`` half-float wherever the bundle
#: stays exact for its source, ``half`` everywhere it can, ``float`` float32 throughout
#: (the bytes of bundles before issue 21). See fourtex.formats.storage, docs/formats.md.
BUNDLE_STORAGES = ("auto", "half", "float")
DEFAULT_BUNDLE_STORAGE = "auto"

#: Elongation classes of the spline scheme's bins (docs/spline.md §3): ``floor(log2(l1 / l2))``
#: clamped to 0..4, i.e. l1 / l2 in [1, 2), [2, 4), [4, 8), [8, 16), [16, inf). Measured on
#: the slope at 256²: merging the last two classes costs 6% more error, a sixth class gains
#: under 1%.
SPLINE_ELONGATIONS = 5
