<?xml version="1.0"?>
<package format="2">
  <name>cardswipe_drake</name>
  <version>0.1.0</version>
  <description>Models for the cardswipe-drake simulation: a 7-DOF Barrett WAM (AC-02 inertias),
  a BarrettHand BH8-262 in its single card grasp, and the card reader fixture.</description>
  <maintainer email="dev@cardswipe-drake.invalid">cardswipe-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
