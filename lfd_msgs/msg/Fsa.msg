# A finite-state task representation (thesis Ch. 5.2-5.3).
std_msgs/Header header
string task_name
bool split                       # true after semantic splitting
FsaNode[] nodes                  # includes START and END
FsaEdge[] edges
SemanticSplit[] splits           # splits applied, in order
string model_json                # the full FSA file (versioned JSON), loadable by lfd_fsa
