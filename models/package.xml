<?xml version="1.0"?>
<package format="2">
  <name>pickstation</name>
  <version>0.1.0</version>
  <description>pickstation's robot, gripper and scene models and scenarios.</description>
  <maintainer email="pickstation@example.org">pickstation</maintainer>
  <license>BSD-3-Clause</license>
</package>
