"""The evaluation context carries the transition; post() says how many transitions can react."""

from __future__ import annotations

import petri

NET = """
net: n
uses: {events: [go, other], functions: [who]}
places: {a: {tokens: 1}, b: {}, c: {}}
transitions:
  t1: {in: [a], out: [b], on: go, set: {x: "who('q')"}}
  t2: {in: [b], out: [c], set: {y: "who('q')"}}
"""


def test_a_contextual_function_knows_which_transition_asks() -> None:
    asked: list[tuple[str | None, str | None, str]] = []

    def who(ctx, arg: str) -> str:
        asked.append((ctx.transition, ctx.path, arg))
        return f"{ctx.transition}:{arg}"

    env = petri.Environment().event("go").event("other")
    env.function("who", who, context=True)
    e = petri.Engine(petri.loads_yaml(NET), env)
    e.post("go")
    e.run_until_idle()
    # the same call in two transitions is not memoised across them
    assert [a[0] for a in asked] == ["t1", "t2"]
    assert all(a[1] and a[2] == "q" for a in asked)
    assert e.tokens("c")[0]["x"] == "t1:q" and e.tokens("c")[0]["y"] == "t2:q"


def test_a_plain_function_gets_only_its_arguments() -> None:
    env = petri.Environment().event("go").event("other")
    env.function("who", lambda arg: arg.upper())
    e = petri.Engine(petri.loads_yaml(NET), env)
    e.post("go")
    e.run_until_idle()
    assert e.tokens("c")[0]["y"] == "Q"


def test_post_counts_the_transitions_that_can_react() -> None:
    env = petri.Environment().event("go").event("other")
    env.function("who", lambda arg: arg)
    e = petri.Engine(petri.loads_yaml(NET), env)
    e.run_until_idle()
    assert e.post("other") == 0  # declared, but nothing listens for it
    assert e.post("go") == 1
    e.run_until_idle()
    assert e.post("go") == 0  # t1's place is empty now
