"""The parser of the ``leafusd`` command (:class:`Parser`), apart from the commands so that each command's module
can import it: the package's ``__init__`` imports the commands to build the parser."""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn, Protocol

from .terminal import printable


class AddsArguments(Protocol):
    """A parser or an argument group: what ``add_argument`` is called on."""

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action: ...


class Options:
    """Where options are added: a parser or one of its argument groups, as :meth:`Parser.core_options` gives it.

    Every option added here is recorded in the parser's ``actions``; with a ``call``, its dest is also listed as a
    keyword argument of that core function (:meth:`Parser.core_keywords`)."""

    def __init__(self, parser: Parser, container: AddsArguments, call: str | None) -> None:
        self.parser, self.container, self.call = parser, container, call

    def add_argument(self, *args, **kwargs) -> argparse.Action:
        action = self.container.add_argument(*args, **kwargs)
        if self.container is not self.parser:  # a group's options reach the parser without its add_argument
            self.parser.actions.append(action)
        if self.call is not None:
            self.parser.keywords.setdefault(self.call, []).append(action.dest)
        return action


class Parser(argparse.ArgumentParser):
    """argparse, with a suggestion for a mistyped command or option, and the options a command passes to its core.

    argparse lists neither a parser's options nor its subcommands in its public API, so this parser keeps them as
    they are added: ``actions`` (its own, its parents' and its groups'; a group's options are added through
    :meth:`core_options`) and ``commands`` (the parsers of :meth:`add_command`).
    """

    def __init__(self, *args, parents: Sequence[Parser] = (), **kwargs) -> None:
        # set before argparse's own __init__, which adds -h with add_argument; parents' options come in without it
        self.actions: list[argparse.Action] = [a for p in parents for a in p.actions]
        self.commands: dict[str, Parser] = {}
        self.keywords: dict[str, list[str]] = {}
        self._subcommands: Any = None  # what add_subparsers returns, once a command is added
        super().__init__(*args, parents=list(parents), **kwargs)

    def add_argument(self, *args, **kwargs) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self.actions.append(action)
        return action

    def core_options(self, *, call: str = "core", title: str | None = None) -> Options:
        """Where to add the options that go to the core function ``call`` unchanged, as the keyword argument of
        their dest's name (in a new argument group when ``title`` is given)."""
        return Options(self, self.add_argument_group(title) if title else self, call)

    def core_keywords(self, args: argparse.Namespace, call: str = "core") -> dict:
        """The values of the options added through ``core_options(call=call)``, by dest."""
        return {dest: getattr(args, dest) for dest in self.keywords.get(call, [])}

    def flag(self, dest: str) -> str | None:
        """The option (its long spelling) that sets ``dest``, or None: the name the CLI shows for the core's
        parameter of that name."""
        return next((a.option_strings[-1] for a in self.actions if a.dest == dest and a.option_strings), None)

    def spell_keywords(self, text: str, dests: Sequence[str] | None = None) -> str:
        """``text`` with the core's keyword arguments spelled as this command's options: ``(allow_outside=True)``
        becomes ``(--allow-outside)``, ``frames=A:B`` ``--frames``; for ``dests``, or every option's dest."""
        for dest in dict.fromkeys(a.dest for a in self.actions) if dests is None else dests:
            if (flag := self.flag(dest)) is not None:
                text = re.sub(rf"\b{re.escape(dest)}=\w+(?::\w+)?", flag, text)  # frames=A:B too
        return text

    def add_command(self, name: str, helptext: str, example: str, *, parents: Sequence[Parser]) -> Parser:
        """A subcommand's parser, with ``helptext`` as its help and description and ``example`` as its epilog."""
        if self._subcommands is None:
            self._subcommands = self.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
        p = self._subcommands.add_parser(name, parents=parents, help=helptext, description=helptext,
                                           allow_abbrev=False, epilog=f"example:\n  {example}",
                                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(parser=p)
        self.commands[name] = p
        return p

    def error(self, message: str) -> NoReturn:
        # what to suggest from: the commands and every option, the commands' too (the top parser reports an
        # unrecognized option of any command)
        choices = list(self.commands) + [o for p in (self, *self.commands.values()) for a in p.actions
                                         for o in a.option_strings]
        # what the user typed, as argparse quotes it: an invalid choice, or unrecognized options
        typed = re.findall(r"invalid choice: '([^']*)'", message)
        unrecognized = re.search(r"unrecognized arguments: (.*)", message)
        if unrecognized:
            typed += [w.split("=")[0] for w in unrecognized.group(1).split() if w.startswith("-")]
        hint = ""
        for w in typed:
            close = difflib.get_close_matches(w, choices, n=1, cutoff=0.6)
            if close and close[0] != w:
                hint = f" (did you mean {close[0]!r}?)"
                break
        self.print_usage(sys.stderr)
        self.exit(2, printable(f"{self.prog}: error: {message}{hint}") + "\n")  # unrecognized arguments are raw
