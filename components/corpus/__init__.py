"""Object corpora: procedural (and later scanned) meshes with an instance-level train/test split."""
from components.corpus.corpus import CORPUS_PRESETS, SPLITS, Corpus, CorpusConfig, CorpusInstance
from components.corpus.registry import ObjectClass, make_object_class, register_object_class, registered_classes

__all__ = ["CORPUS_PRESETS", "SPLITS", "Corpus", "CorpusConfig", "CorpusInstance", "ObjectClass",
           "make_object_class", "register_object_class", "registered_classes"]
