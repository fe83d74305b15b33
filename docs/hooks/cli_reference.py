"""MkDocs hook: the command-line reference page is made from ``rlseg``'s own parser."""

import argparse
import os

MARKER = "<!-- rlseg-cli-reference -->"


def _sections(parser: argparse.ArgumentParser, prefix: str) -> list[str]:
    out = [f"## `{prefix}`\n\n```text\n{parser.format_help()}```\n"]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _sections(sub, f"{prefix} {name}")
    return out


def on_page_markdown(markdown, page, **kwargs):
    if MARKER not in markdown:
        return markdown
    from rlseg_core.cli import build_parser

    os.environ["COLUMNS"] = "100"
    return markdown.replace(MARKER, "\n".join(_sections(build_parser(), "rlseg")))
