"""``python -m wzbench.agenthost``: an agent host (wzbench.agenthost.host) or, with ``--zygote``, the fork server
that forks one per route (wzbench.agenthost.zygote)."""
import sys

if "--zygote" in sys.argv[1:]:
    from wzbench.agenthost.zygote import main
else:
    from wzbench.agenthost.host import main

sys.exit(main())
