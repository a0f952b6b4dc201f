# One semantic split of an FSA node (thesis Ch. 5.3.2).
string node                      # node that was split
string node_a                    # new node with the exemplars whose parents are in parents_in
string node_b                    # new node with the exemplars whose parents are in parents_out
string criterion                 # "frame" (a), "successor" (b) or "length" (c)
string[] parents_in
string[] parents_out
float64 ks_statistic             # z of the Kolmogorov-Smirnov test (length criterion), else 0
float64 p_value                  # p-value of that test, else 1
