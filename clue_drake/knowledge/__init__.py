"""Offline commonsense knowledge (paper §III-D/E): the predefined room set, the
per-target LLM answers (P(room | target), contextual room and objects), the loader
that derives H (eq. 7) and the weights (eq. 9), the LLM build tool and open-vocabulary
resolution. ``KnowledgeBase.load().target("sofa")`` is the usual entry point."""

from clue_drake.knowledge.loader import KnowledgeBase, KnowledgeFileError, default_path
from clue_drake.knowledge.open_vocab import OpenVocabError
from clue_drake.knowledge.schema import KnowledgeSchemaError, TargetKnowledge

__all__ = ["KnowledgeBase", "KnowledgeFileError", "KnowledgeSchemaError", "OpenVocabError",
           "TargetKnowledge", "default_path"]
