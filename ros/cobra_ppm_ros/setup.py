"""catkin_python_setup() reads this: the bridge's Python package lives in src/."""

from catkin_pkg.python_setup import generate_distutils_setup
from setuptools import setup

setup(**generate_distutils_setup(packages=["cobra_ppm_ros"], package_dir={"": "src"}))
