"""Sphinx configuration of the shapeflow documentation (``make docs``).

The build is strict: ``make docs`` runs ``sphinx-build -W --keep-going -n``, so a warning, a
broken cross-reference or a tutorial that raises fails it. Tutorials are jupytext percent
scripts (``*.py``) executed by MyST-NB at build time.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

# Quiet build: the tutorials' kernels do not warn about frozen modules and the debugger, and
# MyST does not print its whole configuration at every build.
os.environ.setdefault("PYDEVD_DISABLE_FILE_VALIDATION", "1")
os.environ.setdefault("JUPYTER_PLATFORM_DIRS", "1")


class _NoConfigDump(logging.Filter):
    """Drop the 'myst vX: MdParserConfig(...)' and 'myst-nb vX: NbParserConfig(...)' lines."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "ParserConfig(" not in record.getMessage()


def setup(app) -> None:  # noqa: ANN001 -- sphinx's application
    for handler in logging.getLogger("sphinx").handlers:
        handler.addFilter(_NoConfigDump())

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

from shapeflow_docs import MATHJAX_PATH

import shapeflow

# -- Project ------------------------------------------------------------------

project = "shapeflow"
author = "the shapeflow developers"
copyright = "the shapeflow developers"
release = shapeflow.__version__  # the single source: shapeflow/_version.py
version = release

# -- Extensions ---------------------------------------------------------------

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_nb",
    "sphinx_copybutton",
    "shapeflow_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".py": "myst-nb"}
exclude_patterns = ["_build", "_ext", "conf.py", "**/__pycache__", "**/.ipynb_checkpoints", "Thumbs.db", ".DS_Store"]
root_doc = "index"
nitpicky = True

# Names outside this project cannot be resolved offline (no intersphinx inventories are
# fetched): references to them are not checked. Every shapeflow name is.
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|xarray|xr|scipy|matplotlib|mpl|mpl_toolkits|numba|typer|click|rich|dask|distributed|zarr|h5py)(\..*)?"),
    (r"py:.*", r"(typing|collections|collections\.abc|pathlib|os|concurrent|concurrent\.futures|ast|enum|dataclasses|abc|types|io|json|multiprocessing|threading|datetime)(\..*)?"),
    (r"py:.*", r"(Path|PathLike|Callable|Mapping|Sequence|Iterable|Iterator|Any|Protocol|NamedTuple|TypeVar|Enum|ABC|Figure|Axes|Normalize|Legendre|Dataset|DataArray|ndarray|Future|F)"),
    (r"py:.*", r"(typer|click)\._click.*"),
    # private names (a leading underscore) are not part of the documented API
    (r"py:.*", r"shapeflow(\.\w+)*\._\w+(\..*)?"),
]

# -- MyST and notebooks -------------------------------------------------------

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "fieldlist", "attrs_inline"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

nb_custom_formats = {".py": ["jupytext.reads", {"fmt": "py:percent"}]}
nb_execution_mode = os.environ.get("SHAPEFLOW_DOCS_EXECUTE", "cache")  # "off" for a quick text-only build
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_execution_in_temp = True  # files a tutorial writes (run.nc, ...) go to a temporary folder
nb_merge_streams = True
nb_output_stderr = "remove-warn"  # stray stderr in a tutorial (a warning, a progress bar) is a build warning
nb_render_image_options = {"align": "center"}

# -- autodoc ------------------------------------------------------------------

autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = False
autodoc_inherit_docstrings = False
autoclass_content = "class"
autosummary_generate = False
python_use_unqualified_type_names = True
add_module_names = False

# -- Math (served from the build folder: the site works offline) --------------

mathjax_path = MATHJAX_PATH
mathjax3_config = {"tex": {"tags": "ams"}, "loader": {"load": []}}

# -- HTML ---------------------------------------------------------------------

html_theme = "furo"
html_title = f"shapeflow {release}"
html_static_path = ["_static"]
html_css_files = ["shapeflow.css"]
html_last_updated_fmt = None
html_copy_source = False
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": True,
    "source_edit_link": None,
}
copybutton_prompt_text = r"\$ |>>> "
copybutton_prompt_is_regexp = True

# Options like --resume must stay two hyphens, quotes straight: no typographic substitutions.
smartquotes = False
