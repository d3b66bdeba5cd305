<?xml version="1.0"?>
<package format="2">
  <name>navtrack</name>
  <version>0.1.0</version>
  <description>Models for navtrack: the two-link arm of Sakurama and Nakano and its scenarios.</description>
  <maintainer email="navtrack@example.org">navtrack</maintainer>
  <license>BSD-3-Clause</license>
</package>
