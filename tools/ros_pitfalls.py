"""Probe rclpy 7.x (Jazzy) shutdown/executor/fork behaviour; each case runs in its own process.

    .venv/bin/python tools/ros_pitfalls.py     # prints one line per case: name, rc, seconds, note
Loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), a private ROS_DOMAIN_ID per case.
"""
import os
import subprocess
import sys
import textwrap
import time

PRE = textwrap.dedent("""
    import os, sys, threading, time
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.executors import SingleThreadedExecutor, MultiThreadedExecutor, ExternalShutdownException
    from std_msgs.msg import Float64MultiArray
""")

# spin in a thread, shut the context down from the main thread (one case per executor)
SPIN_THEN_SHUTDOWN = """
        rclpy.init(); n = rclpy.create_node("a"); ex = {executor}; ex.add_node(n)
        err = []
        def run():
            try: ex.spin()
            except BaseException as e: err.append(type(e).__name__)
        t = threading.Thread(target=run); t.start(); time.sleep(0.5)
        rclpy.shutdown(); t.join(5); print("alive" if t.is_alive() else "joined", err)
    """

CASES = {
    "thread_spin_then_rclpy_shutdown": SPIN_THEN_SHUTDOWN.format(executor="SingleThreadedExecutor()"),
    "thread_multithreaded_spin_then_shutdown": SPIN_THEN_SHUTDOWN.format(executor="MultiThreadedExecutor(num_threads=2)"),
    "executor_shutdown_from_other_thread": """
        rclpy.init(); n = rclpy.create_node("a"); ex = SingleThreadedExecutor(); ex.add_node(n)
        t = threading.Thread(target=ex.spin); t.start(); time.sleep(0.5)
        print("executor.shutdown ->", ex.shutdown(timeout_sec=2)); t.join(5)
        print("alive" if t.is_alive() else "joined"); n.destroy_node(); rclpy.shutdown()
    """,
    "exit_without_destroy_or_shutdown": """
        rclpy.init(); n = rclpy.create_node("a"); p = n.create_publisher(Float64MultiArray, "x", 10)
        p.publish(Float64MultiArray(data=[1.0])); print("leaving with live node")
    """,
    "double_init_raises": """
        rclpy.init()
        try: rclpy.init(); print("no error")
        except RuntimeError as e: print("RuntimeError:", e)
        rclpy.shutdown()
        try: rclpy.shutdown(); print("second shutdown ok")
        except Exception as e: print(type(e).__name__, e)
        print("try_shutdown ->", rclpy.try_shutdown())
    """,
    "reinit_after_shutdown": """
        for i in range(3):
            rclpy.init(); n = rclpy.create_node(f"a{i}"); n.destroy_node(); rclpy.shutdown()
        print("3 init/shutdown cycles ok")
    """,
    "context_manager_init": """
        with rclpy.init():
            print("rclpy.init() as context manager works")
    """,
    "explicit_context_manager": """
        from rclpy.context import Context
        with Context() as ctx:
            n = rclpy.create_node("a", context=ctx); ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(n); ex.spin_once(timeout_sec=0.1); print("Context() as ctx ok, ok=", ctx.ok())
            n.destroy_node()
        print("after with: ok=", ctx.ok())
    """,
    "spin_until_future_complete_timeout": """
        rclpy.init(); n = rclpy.create_node("a"); from rclpy.task import Future
        f = Future(); t0 = time.monotonic(); rclpy.spin_until_future_complete(n, f, timeout_sec=1.0)
        print("returned after %.2fs done=%s" % (time.monotonic() - t0, f.done())); rclpy.shutdown()
    """,
    "fork_child_after_parent_init": """
        import multiprocessing as mp
        rclpy.init(); n = rclpy.create_node("parent")
        def child():
            import rclpy
            try:
                rclpy.init(); c = rclpy.create_node("child"); print("child init ok", flush=True)
                rclpy.shutdown()
            except Exception as e:
                print("child:", type(e).__name__, e, flush=True)
        ctx = mp.get_context("fork"); p = ctx.Process(target=child); p.start(); p.join(15)
        print("fork child", "HUNG" if p.is_alive() else f"exit={p.exitcode}")
        if p.is_alive(): p.kill()
        rclpy.shutdown()
    """,
    "spawn_child_after_parent_init": """
        import multiprocessing as mp
        def child():
            import os; os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
            import rclpy; rclpy.init(); rclpy.create_node("child"); rclpy.shutdown()
        if __name__ == "__main__":
            rclpy.init(); n = rclpy.create_node("parent")
            ctx = mp.get_context("spawn"); p = ctx.Process(target=child); p.start(); p.join(30)
            print("spawn child", "HUNG" if p.is_alive() else f"exit={p.exitcode}")
            rclpy.shutdown()
    """,
    # synchronous Client.call() from inside a callback of the same SingleThreadedExecutor
    "sync_call_inside_callback_deadlocks": """
        from std_srvs.srv import Trigger
        rclpy.init(); n = rclpy.create_node("a"); ex = SingleThreadedExecutor(); ex.add_node(n)
        n.create_service(Trigger, "t", lambda req, resp: resp)
        cli = n.create_client(Trigger, "t"); cli.wait_for_service(timeout_sec=5)
        out = []
        def cb():
            timer.cancel(); t0 = time.monotonic()
            r = cli.call(Trigger.Request(), timeout_sec=2.0)
            out.append("call() returned %s after %.1fs" % (r, time.monotonic() - t0))
        timer = n.create_timer(0.1, cb)
        end = time.monotonic() + 4
        while not out and time.monotonic() < end: ex.spin_once(timeout_sec=0.1)
        print(out[0] if out else "no result"); rclpy.shutdown()
    """,
    # awaiting call_async inside a callback: the pending coroutine keeps the default
    # MutuallyExclusiveCallbackGroup busy, so a client/service in that group never runs
    "await_call_async_same_default_group": """
        from std_srvs.srv import Trigger
        rclpy.init(); n = rclpy.create_node("a"); ex = SingleThreadedExecutor(); ex.add_node(n)
        def srv(req, resp):
            resp.success = True; return resp
        n.create_service(Trigger, "t", srv)
        cli = n.create_client(Trigger, "t"); cli.wait_for_service(timeout_sec=5)
        out = []
        async def cb():
            timer.cancel(); r = await cli.call_async(Trigger.Request()); out.append(r.success)
        timer = n.create_timer(0.1, cb)
        end = time.monotonic() + 3
        while not out and time.monotonic() < end: ex.spin_once(timeout_sec=0.1)
        print("result after 3 s:", out or "none (blocked)"); rclpy.shutdown()
    """,
    "await_call_async_separate_groups": """
        from std_srvs.srv import Trigger
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
        rclpy.init(); n = rclpy.create_node("a"); ex = SingleThreadedExecutor(); ex.add_node(n)
        def srv(req, resp):
            resp.success = True; return resp
        n.create_service(Trigger, "t", srv, callback_group=MutuallyExclusiveCallbackGroup())
        cli = n.create_client(Trigger, "t", callback_group=MutuallyExclusiveCallbackGroup())
        cli.wait_for_service(timeout_sec=5)
        out = []
        async def cb():
            timer.cancel(); r = await cli.call_async(Trigger.Request()); out.append(r.success)
        timer = n.create_timer(0.1, cb)
        end = time.monotonic() + 3
        while not out and time.monotonic() < end: ex.spin_once(timeout_sec=0.1)
        print("result:", out); rclpy.shutdown()
    """,
}


def main():
    import tempfile
    for i, (name, body) in enumerate(CASES.items()):
        src = PRE + textwrap.dedent(body)
        with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
            fh.write(src)
        env = dict(os.environ, ROS_DOMAIN_ID=str(60 + i))
        t0 = time.monotonic()
        try:
            r = subprocess.run([sys.executable, fh.name], capture_output=True, text=True,
                               timeout=60, env=env)
            rc, out, err = r.returncode, r.stdout.strip(), r.stderr.strip()
        except subprocess.TimeoutExpired as e:
            rc, out, err = "TIMEOUT", (e.stdout or b"").decode(), ""
        os.unlink(fh.name)
        tail = err.splitlines()[-1] if err else ""
        print(f"{name}: rc={rc} {time.monotonic() - t0:.2f}s | {out.replace(chr(10), ' / ')}"
              + (f" | stderr: {tail[:200]}" if tail else ""), flush=True)


if __name__ == "__main__":
    main()
