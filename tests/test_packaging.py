"""pyproject.toml as setuptools reads it when ``make`` installs the package: no deprecation."""

import tomllib
import warnings
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def test_pyproject_reads_without_a_deprecation():
    setuptools = pytest.importorskip("setuptools")
    if Version(setuptools.__version__) < Version("77"):
        pytest.skip(f"setuptools {setuptools.__version__} predates the SPDX license string (77)")
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # setuptools' deprecations (the license table) fail
        apply_configuration(Distribution(), PYPROJECT)


def test_build_requires_a_setuptools_that_reads_the_spdx_license():
    conf = tomllib.loads(PYPROJECT.read_text())
    assert isinstance(conf["project"]["license"], str), "project.license: an SPDX string"
    (req,) = [Requirement(r) for r in conf["build-system"]["requires"]
              if Requirement(r).name == "setuptools"]
    assert not req.specifier.contains("76.99"), f"{req}: the SPDX license needs setuptools>=77"
