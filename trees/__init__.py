"""Mission trees: the built-in tree files (:mod:`anticipate.trees.builtin`), the tree file format
(:mod:`anticipate.trees.xml_reader`, :mod:`anticipate.trees.xml_writer`) and the control nodes it
maps to."""

from anticipate.trees.builtin import TREES, load_builtin, load_subtree, mission_tree, tree_file
from anticipate.trees.mission import mission_blackboard

__all__ = ["TREES", "load_builtin", "load_subtree", "mission_blackboard", "mission_tree", "tree_file"]
