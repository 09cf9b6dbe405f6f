"""CAN across processes: ``hil sil --can udp_multicast:...`` and a CanLink in another process.

python-can's ``udp_multicast`` would send through the real network interface, so this runs only
inside a network namespace created here with nothing but loopback (``unshare -n``), and the
script refuses to start if it sees any other interface. Skips without root, without
``unshare``/``ip``, or without msgpack (which ``udp_multicast`` needs).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

GROUP = "239.74.163.2"

_SCRIPT = textwrap.dedent(f"""
    set -eu
    ip link set lo up
    ip link set lo multicast on
    ip route add 224.0.0.0/4 dev lo
    # Refuse to run unless loopback is the only interface: multicast must not leave this host.
    [ "$(ip -o link | wc -l)" = "1" ] || {{ echo "NOT-ISOLATED"; exit 3; }}
    {sys.executable} -c 'from hil.commands.sil import sil_command; sil_command()' \\
        --can udp_multicast:{GROUP} --speed 4 --duration 20 &
    SIL=$!
    {sys.executable} - <<'PY'
    import asyncio
    from firmware_iface import ActuatorCommand, open_link

    async def main():
        async with open_link("can:udp_multicast:{GROUP}") as link:
            first = await link.next_telemetry(5.0)
            await link.arm(timeout=5.0)
            for _ in range(40):
                await link.send_command(ActuatorCommand(2500.0, 0.0, 0.0))
                await asyncio.sleep(0.05)
            driven = link.latest_telemetry
            assert driven.u_m_s > first.u_m_s + 0.15, (first, driven)
            await link.disarm(timeout=5.0)
            assert not link.status.armed
            print("CROSS-PROCESS-CAN-OK", round(first.u_m_s, 3), round(driven.u_m_s, 3))

    asyncio.run(asyncio.wait_for(main(), 30))
    PY
    kill $SIL
    wait $SIL || true
""")


def test_can_across_processes_in_a_private_network_namespace() -> None:
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("needs root, unshare and ip to make a loopback-only network namespace")
    if importlib.util.find_spec("msgpack") is None:
        pytest.skip("python-can's udp_multicast needs msgpack")
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True, timeout=10)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a network namespace: {probe.stderr.decode(errors='replace').strip()}")
    result = subprocess.run(["unshare", "-n", "bash", "-c", _SCRIPT], capture_output=True, text=True, timeout=60,
                            cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    assert "NOT-ISOLATED" not in result.stdout
    assert "CROSS-PROCESS-CAN-OK" in result.stdout, result.stdout[-2000:] + result.stderr[-3000:]
