#!/usr/bin/env python3
"""Write the Zenoh security files of one mission (passwords, router ACL, client configs).

    .venv/bin/python scripts/make_zenoh_credentials.py --run demo --uavs 10 --out build/zsec \\
        --listen tcp/0.0.0.0:7447 --connect tcp/192.168.1.10:7447 [--tls]

``--tls`` also creates a test CA with ``openssl`` (one key pair per user, CN = user name, and a
router certificate for ``--router-name``/127.0.0.1/localhost), makes the router listen on TLS and
points every client at the CA; ``--mtls`` also gives each client its certificate and binds the
ACL subjects to the CN. The CA is for tests and labs: keep ``ca.key`` off the drones.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

from protocol.zenoh_security import TlsFiles, mission_users, secure_mission_configs


class OpensslError(RuntimeError):
    """openssl is missing or one of its commands failed (the message holds its stderr)."""


def _openssl(args: list[str], openssl: str) -> None:
    proc = subprocess.run([openssl, *args], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise OpensslError(f"openssl {' '.join(args[:2])} failed: {proc.stderr.strip()}")


def _key_and_cert(
    out: Path, name: str, ca: TlsFiles, sans: Iterable[str], usage: str, openssl: str, days: int
) -> TlsFiles:
    key, csr, cert, ext = (out / f"{name}{s}" for s in (".key", ".csr", ".pem", ".ext"))
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    _openssl(["req", *ec, "-keyout", str(key), "-out", str(csr), "-subj", f"/CN={name}"], openssl)
    lines = ["basicConstraints=CA:FALSE", f"extendedKeyUsage={usage}"]
    sans = list(sans)
    if sans:
        lines.append("subjectAltName=" + ",".join(sans))
    ext.write_text("\n".join(lines) + "\n")
    assert ca.key is not None and ca.cert is not None
    _openssl(
        [
            *("x509", "-req", "-in", str(csr), "-CA", str(ca.cert), "-CAkey", str(ca.key)),
            *("-CAcreateserial", "-out", str(cert), "-days", str(days), "-extfile", str(ext)),
        ],
        openssl,
    )
    csr.unlink()
    ext.unlink()
    key.chmod(0o600)
    return TlsFiles(ca_cert=ca.ca_cert, cert=cert, key=key)


def make_test_pki(
    out_dir: Path,
    client_names: Iterable[str],
    *,
    router_hosts: Iterable[str] = ("127.0.0.1", "localhost"),
    openssl: str | None = None,
    days: int = 30,
) -> dict[str, TlsFiles]:
    """A throw-away CA plus ``router`` and one client certificate per name (CN = name).

    Returns ``{"ca": ..., "router": ..., <name>: ...}``; raises :class:`OpensslError` when
    ``openssl`` is not installed or fails.
    """
    exe = openssl or shutil.which("openssl")
    if exe is None:
        raise OpensslError("openssl not found on PATH")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ca_key, ca_pem = out / "ca.key", out / "ca.pem"
    _openssl(
        [
            *("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1"),
            *("-nodes", "-keyout", str(ca_key), "-out", str(ca_pem), "-days", str(days)),
            *("-subj", "/CN=emcon-test-ca"),
        ],
        exe,
    )
    ca_key.chmod(0o600)
    ca = TlsFiles(ca_cert=ca_pem, cert=ca_pem, key=ca_key)
    sans = [
        ("IP:" if h.replace(".", "").isdigit() or ":" in h else "DNS:") + h for h in router_hosts
    ]
    pki = {"ca": ca, "router": _key_and_cert(out, "router", ca, sans, "serverAuth", exe, days)}
    for name in client_names:
        pki[name] = _key_and_cert(out, name, ca, [], "clientAuth", exe, days)
    return pki


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--run", required=True, help="run name (one key chunk)")
    ap.add_argument("--uavs", type=int, required=True, help="number of companions (ids 0..N-1)")
    ap.add_argument("--out", type=Path, required=True, help="output directory")
    ap.add_argument("--listen", default=None, help="router listen endpoint")
    ap.add_argument("--connect", default=None, help="endpoint clients connect to")
    ap.add_argument("--tls", action="store_true", help="make a test CA with openssl, use TLS")
    ap.add_argument("--mtls", action="store_true", help="with --tls: client certs, CN bound in ACL")
    ap.add_argument("--router-name", action="append", default=[], help="router DNS name / IP")
    args = ap.parse_args(argv)
    router_tls = None
    client_tls = None
    if args.mtls and not args.tls:
        ap.error("--mtls needs --tls")
    scheme = "tls" if args.tls else "tcp"
    listen = args.listen or f"{scheme}/127.0.0.1:7447"
    try:
        if args.tls:
            hosts = ["127.0.0.1", "localhost", *args.router_name]
            pki = make_test_pki(
                args.out / "pki", mission_users(range(args.uavs)), router_hosts=hosts
            )
            router_tls = pki["router"]
            if args.mtls:
                client_tls = {u: pki[u] for u in mission_users(range(args.uavs))}
        configs = secure_mission_configs(
            args.run,
            args.uavs,
            args.out,
            listen_endpoint=listen,
            connect_endpoint=args.connect,
            router_tls=router_tls,
            client_tls=client_tls,
        )
    except (ValueError, OpensslError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"router config      {configs.router_config}")
    print(f"user dictionary    {configs.dictionary_file}")
    print(f"simhost client     {configs.simhost_client_config}")
    for k, path in configs.companion_configs.items():
        print(f"companion {k:<3}      {path}")
    print(f"clients connect to {configs.connect_endpoint}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
