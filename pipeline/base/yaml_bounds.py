"""Size bounds on the YAML the pipeline reads (params.yaml, a study spec): a huge file or an alias
bomb (a few hundred bytes whose aliases expand to billions of nodes) is refused before it is built,
instead of hanging every stage."""

from __future__ import annotations

from functools import cache

import yaml
from omegaconf._utils import get_yaml_loader

YAML_MAX_BYTES = 4 << 20  # params.yaml is a few kB; a study spec less
YAML_MAX_NODES = 200_000  # nodes of the document with every alias expanded (an alias bomb: billions)


class YamlTooLarge(yaml.YAMLError):
    """A YAML document beyond the size bounds: refused before it is built."""


def check_yaml_size(data: bytes | str) -> None:
    """Refuse a document over YAML_MAX_BYTES, or whose aliases expand it past YAML_MAX_NODES
    nodes (counted on the parser's events, before anything is built)."""
    if len(data) > YAML_MAX_BYTES:
        raise YamlTooLarge(f"{len(data)} bytes, beyond the bound of {YAML_MAX_BYTES}")
    if (b"*" if isinstance(data, bytes) else "*") not in data:
        return  # no alias: at most one node per byte
    sizes: dict[str, int] = {}  # anchor: its node's expanded size
    stack: list[list] = [[None, 0]]  # open collections: [anchor, expanded size so far]
    for event in yaml.parse(data, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            stack.append([event.anchor, 1])
            continue
        if isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            anchor, size = stack.pop()
        elif isinstance(event, yaml.AliasEvent):
            anchor, size = None, sizes.get(event.anchor, 0)
        elif isinstance(event, yaml.ScalarEvent):
            anchor, size = event.anchor, 1
        else:
            continue
        if anchor is not None:
            sizes[anchor] = size
        stack[-1][1] += size
        if stack[-1][1] > YAML_MAX_NODES:
            raise YamlTooLarge(f"its aliases expand it beyond {YAML_MAX_NODES} nodes (an alias bomb?)")


@cache
def yaml_loader() -> type:
    """OmegaConf.load's YAML rules (its float resolver, no timestamps, a duplicate key refused) on
    libyaml's parser, which reads params.yaml about 30 times faster than the pure-Python one; a
    document beyond the size bounds (check_yaml_size) is refused before it is built."""
    rules = get_yaml_loader()
    if not hasattr(yaml, "CSafeLoader"):  # PyYAML built without libyaml
        class Bounded(rules):
            def __init__(self, stream) -> None:
                check_yaml_size(stream)
                super().__init__(stream)

        return Bounded

    class Loader(yaml.CSafeLoader):
        yaml_implicit_resolvers = rules.yaml_implicit_resolvers
        yaml_constructors = rules.yaml_constructors

        def __init__(self, stream) -> None:
            check_yaml_size(stream)
            super().__init__(stream)

        def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
            seen: set[str] = set()
            for key, _ in node.value:
                if key.tag == yaml.resolver.BaseResolver.DEFAULT_SCALAR_TAG:
                    if key.value in seen:
                        raise yaml.constructor.ConstructorError("while constructing a mapping", node.start_mark,
                                                                f"found duplicate key {key.value}", key.start_mark)
                    seen.add(key.value)
            return super().construct_mapping(node, deep=deep)

    return Loader
