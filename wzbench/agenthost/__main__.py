"""``python -m wzbench.agenthost``: the agent host process (wzbench.agenthost.host)."""
import sys

from wzbench.agenthost.host import main

sys.exit(main())
