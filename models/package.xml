<?xml version="1.0"?>
<package format="2">
  <name>v2c_drake_models</name>
  <version>0.1.0</version>
  <description>
    Drake model files of v2c-drake: the UR5 (CB3) arm, the parallel-jaw gripper, the table and
    the 17 object categories of v2c_drake/labels.py. Load them with
    parser.package_map().AddPackageXml("models/package.xml") and URLs such as
    package://v2c_drake_models/ur5/ur5.urdf. Everything here is local: no model refers to a downloaded package.
  </description>
  <maintainer email="v2c-drake@example.com">v2c-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
