<?xml version="1.0"?>
<package format="2">
  <name>coopdrake_models</name>
  <version>0.1.0</version>
  <description>Arm, sensor and beam models of coopdrake (no meshes, no downloads).</description>
  <maintainer email="maintainers@users.noreply.coopdrake.example">coopdrake</maintainer>
  <license>BSD-3-Clause</license>
</package>
