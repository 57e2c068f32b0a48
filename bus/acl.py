"""The cell's Zenoh access-control list, derived from its key expressions and identities.

Protocol knowledge, so it lives in ``bus``: which identity may put, subscribe, query or serve
which key of :class:`bus.keys.CellKeys`. Subjects are certificate common names (mutual TLS),
never Zenoh ids (those are not authenticated). The ACL is deny-by-default and checked by every
session of the cell on ingress (what a remote peer may send us or declare to us); egress to a
cell identity is allowed, since a peer only receives what it could declare an interest in.

Roles (docs/security.md §3):

- ``driver``: publishes ``hw/**`` and ``sim/**`` streams, serves the ``hw/**`` and ``sim/**``
  queryables, holds ``alive/driver/*``.
- ``controller``: publishes ``ctl/**``, sends arm/sensor/sim commands, serves ``ctl/cmd/**``,
  holds ``alive/controller``.
- ``recorder``, ``viewer``: subscribe to state, events and sensor streams only.
- ``operator``: a viewer that may query ``ctl/cmd/operator/<name>`` (pause, resume, step,
  abort, estop); ``engineer``: also ``ctl/cmd/engineer/<name>`` (adds swap). The controller
  maps the key a command arrived on to its role and name (only that identity may query it).
- ``router``: a Zenoh router of the cell; trusted to have applied this same ACL to its own
  links (a message it forwards carries the router's identity, not the sender's).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from bus.errors import BusKeyError
from bus.keys import PREFIX, CellKeys, validate_name

#: every role an identity may have
ROLES = ("driver", "controller", "recorder", "router", "viewer", "operator", "engineer")
#: roles a person may have (``cell keys add-operator --role``)
OPERATOR_ROLES = ("viewer", "operator", "engineer")
#: the commands each operator role may send; the controller checks them again
ROLE_COMMANDS: dict[str, tuple[str, ...]] = {
    "viewer": (),
    "operator": ("pause", "resume", "step", "abort", "estop"),
    "engineer": ("pause", "resume", "step", "abort", "estop", "swap", "teach"),
}
#: the roles whose command key a role may query (an engineer may also use the operator key)
_COMMAND_KEYS = {"viewer": (), "operator": ("operator",), "engineer": ("operator", "engineer")}

_ALL_MESSAGES = [
    "put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
]
_SUBSCRIBE = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]


def command_key(keys: CellKeys | None, role: str, name: str) -> str:
    """The ``ctl/cmd/<role>/<name>`` key only identity ``name`` (of ``role``) may query.

    ``keys=None``: the same key for any cell (``petricell/v1/*/...``), as a key directory made
    without ``--cell`` grants it.
    """
    if role not in OPERATOR_ROLES:
        raise BusKeyError(f"role: {role!r} sends no commands (one of {', '.join(OPERATOR_ROLES)})")
    return f"{_prefix(keys)}/ctl/cmd/{role}/{validate_name(name, 'identity')}"


def _prefix(keys: CellKeys | None) -> str:
    return keys.prefix if keys is not None else f"{PREFIX}/*"


def parse_command_key(keys: CellKeys, key: str) -> tuple[str, str] | None:
    """``(role, name)`` of a ``ctl/cmd/<role>/<name>`` key, or ``None`` for any other key."""
    head = keys.ctl_cmd + "/"
    if not key.startswith(head):
        return None
    parts = key[len(head):].split("/")
    if len(parts) != 2 or parts[0] not in OPERATOR_ROLES:
        return None
    return parts[0], parts[1]


def _adv(exprs: list[str]) -> list[str]:
    # zenoh.ext advanced publishers/subscribers (late-joiner caches) use "<key>/@adv/..." keys:
    # '**' never matches a verbatim '@' chunk, so they are listed explicitly.
    return exprs + [f"{e}/@adv/**" for e in exprs]


def _streams(p: str) -> list[str]:
    """What a viewer may subscribe to under prefix ``p``: state, events and sensor streams."""
    return [*_adv([f"{p}/ctl/state", f"{p}/ctl/marking", f"{p}/ctl/skills", f"{p}/ctl/events", f"{p}/ctl/heartbeat", f"{p}/hw/arm/*/state", f"{p}/hw/ft/*/wrench", f"{p}/sim/clock", f"{p}/sim/truth", f"{p}/alive/**"]), f"{p}/hw/info/*"]


def build_acl(cell_id: str | None, identities: Mapping[str, str]) -> dict[str, Any]:
    """The ``access_control`` block for ``cell_id`` (``None``: any cell) and
    ``{identity name: role}``. Raises :class:`BusKeyError` for a bad name or an unknown role.
    """
    keys = CellKeys(cell_id) if cell_id is not None else None
    p = _prefix(keys)
    by_role: dict[str, list[str]] = {r: [] for r in ROLES}
    for name, role in identities.items():
        validate_name(name, "identity")
        if role not in ROLES:
            raise BusKeyError(f"identity {name!r}: unknown role {role!r} (one of {', '.join(ROLES)})")
        by_role[role].append(name)
    everyone = sorted(identities)
    rules: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    subjects = [{"id": f"id:{n}", "cert_common_names": [n]} for n in everyone]

    def allow(rule_id: str, messages: list[str], exprs: list[str], flows: list[str],
              who: list[str]) -> None:
        if not who:
            return
        rules.append({"id": rule_id, "permission": "allow", "flows": flows,
                      "messages": messages, "key_exprs": exprs})
        policies.append({"rules": [rule_id], "subjects": [f"id:{n}" for n in sorted(who)]})

    hw_driver = _adv([f"{p}/hw/**", f"{p}/sim/**"])
    ctl_out = _adv([f"{p}/ctl/**"])
    # What we may send to any cell identity: it only reaches those that declared an interest,
    # and declarations are what the ingress rules below restrict.
    allow("egress", _ALL_MESSAGES, _adv([f"{p}/**"]), ["egress"], everyone)
    allow("router", _ALL_MESSAGES, _adv([f"{p}/**"]), ["ingress"], by_role["router"])
    allow("driver-publish", ["put", "delete", "declare_queryable", "reply"], hw_driver,
          ["ingress"], by_role["driver"])
    allow("driver-token", ["liveliness_token"], [f"{p}/alive/driver/*"], ["ingress"],
          by_role["driver"])
    allow("driver-listen", _SUBSCRIBE, _adv([f"{p}/ctl/**", f"{p}/alive/**"]),
          ["ingress"], by_role["driver"])
    allow("controller-publish", ["put", "delete", "declare_queryable", "reply"], ctl_out,
          ["ingress"], by_role["controller"])
    # the fast stop path of a safety stop: the controller publishes, the driver subscribes
    allow("controller-halt", ["put"], [f"{p}/hw/arm/*/halt"], ["ingress"], by_role["controller"])
    allow("driver-halt", ["declare_subscriber"], [f"{p}/hw/arm/*/halt"], ["ingress"],
          by_role["driver"])
    allow("controller-token", ["liveliness_token"], [f"{p}/alive/controller"], ["ingress"],
          by_role["controller"])
    # an advanced publisher announces itself with a token under its key's @adv/pub/...: without
    # it a late subscriber (a monitor joining a paused cell) never asks for the cached state
    allow("controller-state-token", ["liveliness_token"], [f"{p}/ctl/**/@adv/**"], ["ingress"],
          by_role["controller"])
    allow("driver-state-token", ["liveliness_token"], [f"{p}/hw/**/@adv/**", f"{p}/sim/**/@adv/**"],
          ["ingress"], by_role["driver"])
    allow("controller-command", ["query", *_SUBSCRIBE], hw_driver, ["ingress"], by_role["controller"])
    watchers = [n for r in ("controller", "recorder", "viewer", "operator", "engineer")
                for n in by_role[r]]
    allow("watch", [*_SUBSCRIBE, "query"], _streams(p), ["ingress"], watchers)
    # Every put in a cell is a state, event or sensor stream (commands are queries), so a
    # subscriber may be as wide as the cell: the controller and the recorder take P/** whole.
    allow("watch-all", ["declare_subscriber"], _adv([f"{p}/**"]), ["ingress"], watchers)
    # Any tool may hold a token of its own (monitors announce themselves); #1562: tokens are
    # not reliably filtered by Zenoh's ACL, so the controller never trusts one alone.
    allow("tool-token", ["liveliness_token"], [f"{p}/alive/tool/**"], ["ingress"], watchers)
    for role in ("operator", "engineer"):
        for name in by_role[role]:
            exprs = [command_key(keys, r, name) for r in _COMMAND_KEYS[role]]
            allow(f"command:{name}", ["query"], exprs, ["ingress"], [name])
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
