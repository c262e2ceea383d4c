"""Zenoh access control for one mission run: who may publish, subscribe and query which keys.

Pure builders (no zenoh import) of the ``access_control`` block of a Zenoh 1.x router config;
:mod:`protocol.zenoh_security` puts them into the router and client configs with credentials.

Who may do what (default deny, enforced by the router, i.e. the node that opens
:func:`router_config`):

- companion ``k`` (user ``uav<k>``): publish ``emcon/<run>/uav/<k>/status``; declare the liveliness
  token ``emcon/<run>/alive/uav/<k>``; subscribe to ``emcon/<run>/uav/<k>/bearings`` and
  ``emcon/<run>/round``; query ``emcon/<run>/uav/<k>/probe``. Nothing else.
- the simhost (user ``simhost``; conductor and sensor): publish the round and every bearings key,
  serve every probe queryable, subscribe to anything of the run, watch and query the liveliness
  tokens of the run.

In a silent mission (``timing="slotted"``, docs/protocol.md "Timings") a companion may publish
nothing but its onboard status (``emcon/<run>/uav/<k>/onboard/status``) and query nothing but its
own sensor (``emcon/<run>/uav/<k>/onboard/probe``); it subscribes to its sensor's bearings and
to the one pre-mission brief (``emcon/<run>/mission``); no liveliness token, no round, no radio
status. The simhost publishes the brief and every onboard bearings key and serves every onboard
probe.

Facts measured with eclipse-zenoh 1.10.2 that shape the rules (docs/security.md):

- Egress *declarations* are filtered by inclusion: a subscriber the simhost declares on
  ``emcon/<run>/uav/*/status`` only reaches companion k if a rule for k allows
  ``declare_subscriber`` egress on a key expression that includes ``uav/*/status``. Without it the
  companion's declared publisher never matches and drops every put (``session.put`` still works).
  So each subject gets egress ``declare_subscriber`` / ``declare_queryable`` on ``emcon/<run>/**``
  (routing metadata only; data stays filtered by the put/query/reply rules).
- Data received by a subscriber needs both the ingress ``declare_subscriber`` and the egress
  ``put`` rule; a query needs ingress ``query`` (asker), egress ``query`` (queryable), ingress
  ``reply`` (queryable) and egress ``reply`` (asker). Liveliness needs ``liveliness_token``
  ingress (owner) and egress (watcher) plus ``declare_liveliness_subscriber`` /
  ``liveliness_query`` ingress for the watcher.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any

from protocol import keys

SIMHOST_USER = "simhost"
"""User name of the simhost (conductor + sensor) client."""

ALL_MESSAGES: tuple[str, ...] = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
"""Every message type a Zenoh 1.x ACL rule can name."""

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


class InvalidSecuritySetting(ValueError):
    """A run name, drone id, credential or endpoint that cannot go into a secure config."""

    def __init__(self, what: str, value: object, why: str) -> None:
        self.what = what
        self.value = value
        super().__init__(f"invalid {what} {value!r}: {why}")


# --------------------------------------------------------------------------- keys


def _check_run(run: str) -> str:
    try:
        return keys.check_run(run)
    except ValueError as exc:
        raise InvalidSecuritySetting("run name", run, str(exc)) from exc


def _check_ids(uav_ids: Iterable[int]) -> tuple[int, ...]:
    ids = tuple(uav_ids)
    for k in ids:
        try:
            keys.check_uav(k)
        except ValueError as exc:
            raise InvalidSecuritySetting("drone id", k, str(exc)) from exc
    if len(set(ids)) != len(ids):
        raise InvalidSecuritySetting("drone ids", ids, "must be unique")
    if not ids:
        raise InvalidSecuritySetting("drone ids", ids, "need at least one companion")
    return tuple(sorted(ids))


def run_prefix(run: str) -> str:
    return keys.run_prefix(_check_run(run))


def companion_user(k: int) -> str:
    """User name of companion ``k``."""
    _check_ids([k])
    return f"uav{k}"


# --------------------------------------------------------------------------- ACL


def _rule(rule_id: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": [flow],
        "messages": list(messages),
        "key_exprs": list(key_exprs),
    }


TIMINGS = ("announced", "slotted")


def _check_timing(timing: str) -> str:
    if timing not in TIMINGS:
        raise InvalidSecuritySetting("timing", timing, f"use one of {TIMINGS}")
    return timing


def companion_rules(run: str, k: int, timing: str = "announced") -> list[dict[str, Any]]:
    """ACL rules of companion ``k`` (ids ``uav<k>-...``)."""
    user = companion_user(k)
    run_prefix(run)
    everything = f"{run_prefix(run)}/**"
    if _check_timing(timing) == "slotted":
        return _silent_companion_rules(run, k, user, everything)
    return [
        _rule(f"{user}-publish-status", "ingress", ["put"], [keys.status_key(run, k)]),
        _rule(f"{user}-alive-token", "ingress", ["liveliness_token"], [keys.alive_key(run, k)]),
        _rule(
            f"{user}-subscribe",
            "ingress",
            ["declare_subscriber"],
            [keys.bearings_key(run, k), keys.round_key(run)],
        ),
        _rule(
            f"{user}-receive", "egress", ["put"], [keys.bearings_key(run, k), keys.round_key(run)]
        ),
        _rule(f"{user}-query-probe", "ingress", ["query"], [keys.probe_key(run, k)]),
        _rule(f"{user}-probe-reply", "egress", ["reply"], [keys.probe_key(run, k)]),
        # Declarations only (publisher/querier matching), see the module docstring.
        _rule(
            f"{user}-see-declarations",
            "egress",
            ["declare_subscriber", "declare_queryable"],
            [everything],
        ),
    ]


def _silent_companion_rules(run: str, k: int, user: str, everything: str) -> list[dict[str, Any]]:
    """A silent companion: onboard status out, onboard probes, its sensor and the brief in."""
    return [
        _rule(f"{user}-publish-status", "ingress", ["put"], [keys.onboard_status_key(run, k)]),
        _rule(
            f"{user}-subscribe",
            "ingress",
            ["declare_subscriber"],
            [keys.onboard_bearings_key(run, k), keys.mission_key(run)],
        ),
        _rule(
            f"{user}-receive",
            "egress",
            ["put"],
            [keys.onboard_bearings_key(run, k), keys.mission_key(run)],
        ),
        _rule(f"{user}-query-probe", "ingress", ["query"], [keys.onboard_probe_key(run, k)]),
        _rule(f"{user}-probe-reply", "egress", ["reply"], [keys.onboard_probe_key(run, k)]),
        _rule(
            f"{user}-see-declarations",
            "egress",
            ["declare_subscriber", "declare_queryable"],
            [everything],
        ),
    ]


def simhost_rules(run: str, timing: str = "announced") -> list[dict[str, Any]]:
    """ACL rules of the simhost client (conductor + sensor), ids ``simhost-...``."""
    everything = f"{run_prefix(run)}/**"
    probes = f"{run_prefix(run)}/uav/*/probe"
    alive = f"{run_prefix(run)}/alive/**"
    if _check_timing(timing) == "slotted":
        onboard_probes = f"{run_prefix(run)}/uav/*/{keys.ONBOARD}/probe"
        return [
            _rule(
                "simhost-publish",
                "ingress",
                ["put"],
                [keys.mission_key(run), f"{run_prefix(run)}/uav/*/{keys.ONBOARD}/bearings"],
            ),
            _rule("simhost-subscribe", "ingress", ["declare_subscriber"], [everything]),
            _rule("simhost-receive", "egress", ["put"], [everything]),
            _rule(
                "simhost-serve-probe", "ingress", ["declare_queryable", "reply"], [onboard_probes]
            ),
            _rule("simhost-probe-query", "egress", ["query"], [onboard_probes]),
            _rule(
                "simhost-see-declarations",
                "egress",
                ["declare_subscriber", "declare_queryable"],
                [everything],
            ),
        ]
    return [
        _rule(
            "simhost-publish",
            "ingress",
            ["put"],
            [keys.round_key(run), keys.bearings_selector(run)],
        ),
        _rule("simhost-subscribe", "ingress", ["declare_subscriber"], [everything]),
        _rule("simhost-receive", "egress", ["put"], [everything]),
        _rule("simhost-serve-probe", "ingress", ["declare_queryable", "reply"], [probes]),
        _rule("simhost-probe-query", "egress", ["query"], [probes]),
        _rule(
            "simhost-watch-alive",
            "ingress",
            ["declare_liveliness_subscriber", "liveliness_query"],
            [alive],
        ),
        _rule("simhost-alive-tokens", "egress", ["liveliness_token"], [alive]),
        _rule(
            "simhost-see-declarations",
            "egress",
            ["declare_subscriber", "declare_queryable"],
            [everything],
        ),
    ]


def _subject(user: str, cert_cn: bool) -> dict[str, Any]:
    subject: dict[str, Any] = {"id": user, "usernames": [user]}
    if cert_cn:
        subject["cert_common_names"] = [user]
    return subject


def access_control(
    run: str,
    uav_ids: Iterable[int],
    *,
    require_cert_cn: bool = False,
    timing: str = "announced",
) -> dict[str, Any]:
    """The ``access_control`` block: default deny, one subject and policy per user.

    ``require_cert_cn`` (mTLS) makes each subject match only a link whose client certificate
    CN equals the user name *and* whose usrpwd user is that name.
    """
    ids = _check_ids(uav_ids)
    rules = simhost_rules(run, timing)
    subjects: list[dict[str, Any]] = [_subject(SIMHOST_USER, require_cert_cn)]
    policies: list[dict[str, Any]] = [
        {
            "id": f"{SIMHOST_USER}-policy",
            "rules": [r["id"] for r in rules],
            "subjects": [SIMHOST_USER],
        }
    ]
    for k in ids:
        user = companion_user(k)
        own = companion_rules(run, k, timing)
        rules += own
        subjects.append(_subject(user, require_cert_cn))
        policies.append(
            {"id": f"{user}-policy", "rules": [r["id"] for r in own], "subjects": [user]}
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
