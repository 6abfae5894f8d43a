"""Sphinx configuration of adaptquad's documentation.

Build: ``pip install ".[docs]" && python -m sphinx -W --keep-going -b html docs docs/_build/html``
(warnings are errors: a broken cross-reference or a public object without a docstring fails the
build). Markdown pages through MyST, the API reference from numpydoc docstrings, one page per
command from the CLI's own argparse parser, the examples run and rendered by sphinx-gallery.
"""

import os

import adaptquad

# The examples run at reduced size in the build (each reads this variable).
os.environ.setdefault("ADAPTQUAD_EXAMPLE_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

project = "adaptquad"
author = "the adaptquad developers"
copyright = "2026, the adaptquad developers"
release = version = adaptquad.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.json", "auto_examples/*.md5"]
nitpicky = False
root_doc = "index"

# MyST: headings get anchors (the schema's tables link to them), $...$ maths
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# API reference: numpydoc renders the sections; every documented object must have a docstring
autosummary_generate = True
autodoc_default_options = {"members": False}
autodoc_typehints = "none"  # the numpydoc sections give the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks = {"GL08"}  # no docstring -> warning -> error under -W
numpydoc_xref_param_type = False

sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"(__init__|my_controller)\.py",
    "download_all_examples": False,
    "remove_config_comments": True,
    "reset_modules": ("matplotlib",),
    "abort_on_example_error": True,
    "show_memory": False,
}

html_theme = "furo"
html_title = f"adaptquad {release}"
html_static_path = []
