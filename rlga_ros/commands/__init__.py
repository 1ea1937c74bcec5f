"""The bodies of ``rlga``'s own subcommands (learn, train-som, evaluate, baseline-reactive).

``rlga_ros.cli`` only builds the parser and dispatches to a ``main(args)``: here, or in the tool wing
that owns the command (``launcher``, ``experiments``, ``seeds``, ``offline``, ...). Nothing in the
package imports ``cli``.
"""
