"""Segmentation scores with known answers: the Hamming distance to true phases under one joint
one-to-one matching, and the sharing figure of thesis Fig. 4.4."""
import numpy as np
import pytest

from lfd_segmentation.metrics import hamming_distance, matched_hamming, sharing


def test_matched_hamming_relabelled_truth_is_zero_and_errors_are_counted():
    truth = [np.array(["reach", "reach", "grasp", "rest"]), np.array(["reach", "grasp", "grasp", "grasp"])]
    est = [np.array([7, 7, 3, 9]), np.array([7, 3, 3, 3])]
    r = matched_hamming(truth, est)
    assert r["distance"] == 0.0 and r["mapping"] == {7: "reach", 3: "grasp", 9: "rest"} and r["per_demo"] == [0, 0]
    est[1][3] = 7                       # one wrong step of eight
    r = matched_hamming(truth, est)
    assert r["distance"] == pytest.approx(1 / 8) and r["per_demo"] == [0.0, pytest.approx(0.25)]


def test_one_matching_for_all_demonstrations_jointly():
    """Each demonstration alone could be matched perfectly, but category 1 means 'a' in one and
    'b' in the other: jointly half the steps are wrong (what the thesis' Fig. 4.4 asks: the same
    skill the same category in every demonstration)."""
    truth = [np.array(list("aabb")), np.array(list("aabb"))]
    est = [np.array([1, 1, 2, 2]), np.array([2, 2, 1, 1])]
    assert all(matched_hamming([t], [e])["distance"] == 0.0 for t, e in zip(truth, est))
    r = matched_hamming(truth, est)
    assert r["distance"] == pytest.approx(0.5) and sorted(r["per_demo"]) == [0.0, 1.0]
    assert r["distance"] == pytest.approx(hamming_distance([np.array([0, 0, 1, 1])] * 2, est))


def test_extra_categories_are_wrong_wherever_used():
    truth = [np.array(list("aaaabbbb"))]
    est = [np.array([0, 0, 5, 5, 1, 1, 6, 6])]         # each skill split in two categories
    r = matched_hamming(truth, est)
    assert r["distance"] == pytest.approx(0.5) and len(r["mapping"]) == 2


def test_matched_hamming_rejects_mismatched_lengths():
    with pytest.raises(ValueError, match="differ in length"):
        matched_hamming([np.array(list("ab"))], [np.array([1, 2, 3])])
    with pytest.raises(ValueError, match="sequences"):
        matched_hamming([np.array(list("ab"))], [])


def test_sharing_counts_steps_in_categories_used_by_half_of_the_other_demonstrations():
    # 4 demonstrations: need >= 2 of the 3 others. Category 0 in all; 1 in three; 2 in two; 3 in one.
    demos = [[0, 0, 1, 1], [0, 1, 2, 2], [0, 1, 2, 3], [0, 0, 0, 3]]
    s = sharing(demos)
    assert s["need"] == 2 and s["num_categories"] == 4 and s["single_demo_categories"] == []
    # shared: 0 (others 3) and 1 (others 2) everywhere; 2 has one other user; 3 one other user
    assert [d["shares"] for d in s["per_demo"]] == [[0, 1], [0, 1], [0, 1], [0]]
    assert s["shared_fraction"] == pytest.approx((4 + 2 + 2 + 3) / 16)
    assert s["per_demo"][2]["categories"] == [0, 1, 2, 3] and s["per_demo"][2]["own"] == []
    s5 = sharing([[0, 1], [0, 2], [0, 3], [0, 4], [0, 0]])
    assert s5["need"] == 2 and s5["single_demo_categories"] == [1, 2, 3, 4] and s5["per_demo"][0]["own"] == [1]
    assert s5["shared_fraction"] == pytest.approx(6 / 10)


def test_sharing_of_a_two_arm_task_counts_other_demonstrations_not_other_arms():
    # 4 demonstrations x 2 arms; the left arm uses 0/1, the right 5/6; category 1 only in d0 and d1,
    # 6 only in d3. Per demonstration id: need >= 2 of the 3 other demonstrations.
    left = [[0, 1], [0, 1], [0, 0], [0, 0]]
    right = [[5, 5], [5, 5], [5, 5], [5, 6]]
    seqs = [x for pair in zip(left, right) for x in pair]
    ids = [d for d in range(4) for _ in range(2)]
    s = sharing(seqs, demo_ids=ids)
    assert s["need"] == 2
    assert [d["shares"] for d in s["per_demo"]] == [[0], [5], [0], [5], [0], [5], [0], [5]]
    assert s["shared_fraction"] == pytest.approx(13 / 16)    # all but the 1s of d0, d1 and the 6 of d3
    assert s["single_demo_categories"] == [6]
    # pooled as 8 demonstrations (what the shared tool counts): need 4 of the 7 others, and a
    # one-arm category has at most 3 other users
    pooled = sharing(seqs)
    assert pooled["need"] == 4 and pooled["shared_fraction"] == 0.0
    with pytest.raises(ValueError, match="demonstration ids"):
        sharing(seqs, demo_ids=ids[:-1])


def test_sharing_leaves_out_the_steps_of_an_inactive_arm():
    # a two-arm task: each arm's sequence has -1 while the other arm is active. Those steps are no
    # category; counted, every demonstration would "share" them (here: 8 of the 16 steps)
    left = [[0, 0, -1, -1], [1, 1, -1, -1], [2, 2, -1, -1]]
    right = [[-1, -1, 5, 5], [-1, -1, 5, 5], [-1, -1, 6, 6]]
    seqs = [x for pair in zip(left, right) for x in pair]
    s = sharing(seqs, demo_ids=[d for d in range(3) for _ in range(2)])
    assert s["num_categories"] == 5 and -1 not in s["single_demo_categories"]
    assert s["shared_fraction"] == pytest.approx(4 / 12)       # only the 5s of d0 and d1
    assert [d["categories"] for d in s["per_demo"]] == [[0], [5], [1], [5], [2], [6]]
