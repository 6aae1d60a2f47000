"""Build step: compile every numba kernel the service uses into NUMBA_CACHE_DIR, by running the real
service until it is ready (its pool workers warm every job path), then stopping it. Using the
service itself (not its internals) keeps this right whatever the workers do to warm up."""

import os
import signal
import subprocess
import sys
import time
import urllib.request

PORT = 8765
env = {**os.environ, "WORLDGEN_HOST": "127.0.0.1", "WORLDGEN_PORT": str(PORT), "WORLDGEN_WORKERS": "1"}
proc = subprocess.Popen([os.path.join(sys.prefix, "bin", "worldgen"), "serve"], env=env)
deadline = time.monotonic() + 900
try:
    while True:
        if proc.poll() is not None:
            sys.exit(f"warm-cache: the service exited with {proc.returncode} before it was ready")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{PORT}/readyz", timeout=2) as r:
                if r.status == 200:
                    break
        except OSError:
            pass
        if time.monotonic() > deadline:
            sys.exit("warm-cache: the service was not ready in 900 s")
        time.sleep(0.2)
    print(f"warm-cache: kernels compiled into {os.environ['NUMBA_CACHE_DIR']}", flush=True)
finally:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
