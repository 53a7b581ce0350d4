#!/bin/bash
# The flight-condition mutants (bench/mutants/flight_conditions.txt).
# Usage: bash bench/flight_condition_mutants.sh
exec bash "$(dirname "$0")/hand_mutants.sh" "$(dirname "$0")/mutants/flight_conditions.txt"
