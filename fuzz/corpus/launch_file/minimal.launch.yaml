launch:
- arg: {name: rate, default: "250"}
- node: {pkg: pe_hybrid, exec: planner, name: planner, namespace: /pe_arm, param: [{name: execute_lead, value: "$(var rate)"}]}
