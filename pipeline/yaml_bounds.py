"""Size bounds on the YAML the pipeline reads (params.yaml, a study spec): a huge file or an alias
bomb (a few hundred bytes whose aliases expand to billions of nodes) is refused before it is built,
instead of hanging every stage."""

from __future__ import annotations

import yaml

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
