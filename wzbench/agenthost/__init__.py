"""The agent host: each route's agent in a process of its own, apart from the judge (docs/running.md, Isolation).

- :mod:`wzbench.agenthost.wire`: the framed JSON protocol and the shared-memory arena for arrays.
- :mod:`wzbench.agenthost.host`: the host process (``python -m wzbench.agenthost``): imports and drives the agent.
- :mod:`wzbench.agenthost.sandbox`: isolation modes (sandbox / process / none), starting and ending the process.
- :mod:`wzbench.agenthost.client`: :class:`HostedAgent`, the judge's side, used by wzbench.runner.session.
"""
