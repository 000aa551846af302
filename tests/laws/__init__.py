"""Tests of teleop_mj.laws, one file per law module: the law functions called directly, against closed forms."""
