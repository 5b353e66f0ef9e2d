"""Skill trees: merging chains (Section 4, Figure 7), the forest records, and skills.

=================  ==============================================================
module             one idea
=================  ==============================================================
``evidence``       Eq. 12 per group, Eq. 15 across groups (block statistics)
``decision``       one merge decision: the hypotheses and the winner
``states``         scaled abstraction states (overlap, alignment, plots)
``overlap``        the boundary tests (``cst_bayes.overlap_tests`` entry points)
``waits``          wait-skill excision (footnote 7)
``alignment``      the alignment bias of the next segmentation
``node``           a skill node and the segments merged into it
``forest``         SkillTree, SkillForest: tables and JSON
``skill``          Skill: initiation set, value fit, policy
``build``          merge_chain, build_tree
=================  ==============================================================
"""

from cst_bayes.trees.build import build_tree, merge_chain
from cst_bayes.trees.decision import MergeDecision, MergeHypothesis
from cst_bayes.trees.forest import SkillForest, SkillTree
from cst_bayes.trees.node import SegmentRef, SkillNode
from cst_bayes.trees.skill import Skill

__all__ = ["MergeDecision", "MergeHypothesis", "SegmentRef", "Skill", "SkillForest",
           "SkillNode", "SkillTree", "build_tree", "merge_chain"]
